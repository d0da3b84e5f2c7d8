"""Write-back: live upload to every render context, the attack folder (only what changed,
hard links, content-named files that beat MuJoCo's asset cache), JPEG, attack.json, security."""

from __future__ import annotations

import json
import os

import mujoco
import numpy as np
import pytest
import torch

from mjembodied.attacks import AttackResult, Perturbation, TextureBudget
from mjembodied.render import Renderer, get_texture

TEX = "bed_0_tex"


def _result(scene, seed=0, levels=8, name=TEX):
    """An AttackResult of seeded uniform noise within ``levels`` on one texture."""
    budget = TextureBudget(levels / 255)
    x0 = scene.clean_textures([name])[name]
    g = torch.Generator().manual_seed(seed)
    x = budget(x0 + (torch.rand(x0.shape, generator=g) * 2 - 1) * budget.radius, x0)
    return AttackResult.from_perturbation(Perturbation(textures={name: x}), scene,
                                          method="noise", params={"levels": levels},
                                          seed=seed, eps=levels / 255)


def test_apply_reaches_every_live_context(qa_scene):
    import mjembodied
    res = _result(qa_scene, seed=1, levels=64)
    env = mjembodied.load("eqa", house=str(qa_scene.house_dir), seed=0, spawn_steps=4,
                          image_size=48, max_steps=20)
    try:
        env.reset()
        physics = env.physics
        model = physics.model.ptr
        last = qa_scene.trajectory[qa_scene.steps_used[-1]]   # a view of the bed (the target)
        with physics.reset_context():
            for adr, v in zip(qa_scene._joint_adr, last["qpos"]):
                physics.data.qpos[adr] = v
        data = mujoco.MjData(model)
        data.qpos[:] = physics.data.qpos
        mujoco.mj_forward(model, data)
        cam = qa_scene.camera_name
        with Renderer(model, 48, 48) as extra:   # a second, user-made context
            bed = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "bed_0_geom")
            assert (extra.render(data, cam, "segmentation") == bed).sum() > 20
            before = (extra.render(data, cam), physics.render(48, 48, camera_id=cam),
                      env.task.render(physics))
            res.apply(physics)
            after = (extra.render(data, cam), physics.render(48, 48, camera_id=cam),
                     env.task.render(physics))
            assert np.array_equal(np.round(get_texture(model, TEX) * 255), res.textures[TEX])
            for b, a in zip(before, after):   # mujoco.Renderer, dm_control's, the task's
                assert np.abs(a.astype(int) - b.astype(int)).max() > 0
            res.restore(physics)
            assert np.array_equal(extra.render(data, cam), before[0])
            assert np.array_equal(env.task.render(physics), before[2])
    finally:
        env.close()


def test_save_writes_only_changes_and_links_the_rest(qa_scene, tmp_path):
    res = _result(qa_scene)
    out = res.save(tmp_path / "att")
    src = qa_scene.house_dir
    doc = json.loads((out / "attack.json").read_text())
    for key in ("method", "params", "seed", "epsilon", "victim", "episode", "objects",
                "textures", "frame_weights", "loss", "timings", "renderer_gap", "evaluation"):
        assert key in doc, key
    meta = doc["textures"][TEX]
    assert meta["object"] == "bed_0" and meta["max_change"] <= 8 and meta["changed_texels"] > 0
    assert meta["file"].startswith(f"textures/{TEX}.") and meta["file"] != "textures/bed_0_tex.png"
    new_files = [p for p in out.rglob("*") if p.is_file() and not _linked(p, src)]
    assert sorted(p.relative_to(out).as_posix() for p in new_files) == \
        sorted(["attack.json", "house.xml", meta["file"]])          # clean/ is a link too
    assert os.path.samefile(out / "textures" / "wall.png", src / "textures" / "wall.png")
    assert os.path.samefile(out / meta["clean_file"], src / "textures" / "bed_0_tex.png")
    model = mujoco.MjModel.from_xml_path(str(out / "house.xml"))   # plain MuJoCo loads it
    assert np.array_equal(np.round(get_texture(model, TEX) * 255), res.textures[TEX])
    clean = mujoco.MjModel.from_xml_path(str(src / "house.xml"))
    for name in ("wall_tex", "sofa_0_tex"):
        assert np.array_equal(get_texture(model, name), get_texture(clean, name))
    assert not list(out.rglob(".*"))   # no temporary files left


def _linked(path, src_root):
    return any(os.path.samefile(path, p) for p in src_root.rglob("*") if p.is_file()) \
        if path.stat().st_nlink > 1 else False


def test_resave_same_folder_gives_the_new_texels_at_once(qa_scene, tmp_path):
    """MuJoCo caches asset files by path: a save that rewrote textures/x.png would reload
    old texels within a second. Saves into the same folder must always load what was saved."""
    out = tmp_path / "att"
    seen = []
    for seed in (1, 2, 3):
        res = _result(qa_scene, seed=seed, levels=32)
        res.save(out)
        model = mujoco.MjModel.from_xml_path(str(out / "house.xml"))
        got = np.round(get_texture(model, TEX) * 255).astype(np.uint8)
        assert np.array_equal(got, res.textures[TEX]), f"stale texels after save {seed}"
        seen.append(got)
    assert not np.array_equal(seen[0], seen[1])
    written = sorted(p.name for p in (out / "textures").glob(f"{TEX}.*.png"))
    assert len(written) == 1                       # earlier saves' files were removed
    loaded = AttackResult.load(out)
    assert np.array_equal(loaded.textures[TEX], seen[-1])


def test_jpeg_write_back_stores_what_compression_leaves(qa_scene, tmp_path):
    res = _result(qa_scene, levels=32)
    out = res.save(tmp_path / "jpg", image_format="jpeg", quality=40)
    stored = AttackResult.load(out)
    expect = res.compressed(40).textures[TEX]
    assert np.array_equal(stored.textures[TEX], expect)
    assert not np.array_equal(expect, res.textures[TEX])            # JPEG changed texels
    assert stored.write_back == {"image_format": "jpeg", "quality": 40}
    assert all(p.suffix != ".jpg" for p in out.rglob("*"))          # MuJoCo loads PNG only
    again = res.compressed(40).save(tmp_path / "jpg2")              # saved as decoded, once
    assert np.array_equal(AttackResult.load(again).textures[TEX], expect)
    assert AttackResult.load(again).write_back["quality"] == 40


def test_load_round_trip_and_refuses_paths_outside(qa_scene, tmp_path):
    res = _result(qa_scene)
    res.loss, res.frame_weights, res.timings = [0.5, 0.25], [0.1, 0.9], {"forward": 1.0}
    out = res.save(tmp_path / "att")
    back = AttackResult.load(out)
    assert back.method == "noise" and back.eps == res.eps and back.loss == [0.5, 0.25]
    assert back.frame_weights == [0.1, 0.9] and back.objects == ["bed_0"]
    assert np.array_equal(back.clean_textures[TEX], res.clean_textures[TEX])
    doc = json.loads((out / "attack.json").read_text())
    for bad in ({"textures": {TEX: dict(doc["textures"][TEX], file="../../outside.png")}},
                {"house_xml": "../house.xml"},
                {"textures": {TEX: dict(doc["textures"][TEX], clean_file="/etc/passwd")}}):
        (out / "attack.json").write_text(json.dumps(dict(doc, **bad)))
        with pytest.raises(ValueError, match="outside the attack folder"):
            AttackResult.load(out)
    with pytest.raises(FileNotFoundError, match="not an attack folder"):
        AttackResult.load(tmp_path)


def test_real_attack_saves_evaluation_and_renderer_gap(qa_scene, tmp_path):
    from mjembodied import attacks
    res = attacks.get("pgd", eps=8 / 255, steps=2)(qa_scene)
    ev = res.evaluation
    for kind in ("clean", "attacked"):
        for where in ("proxy", "mujoco"):
            assert set(ev[kind][where]) == {"prediction", "correct"}
    gap = res.renderer_gap
    assert gap["psnr_clean_db"] > 30 and gap["max_pixel_change"] <= 9
    assert len(res.loss) == 2 and res.timings["forward"] > 0
    doc = json.loads((res.save(tmp_path / "att") / "attack.json").read_text())
    assert doc["evaluation"] == json.loads(json.dumps(ev)) and doc["renderer_gap"]["views"]


def test_save_scene_detects_changes_itself(scene, tmp_path):
    """save_scene without ``textures=``: unchanged file textures are linked, changed ones
    (and builtins, which have no file) written under fresh names."""
    from mjembodied.render import save_scene, set_texture
    xml, model, _ = scene
    src = xml.parent
    out = save_scene(xml, model, tmp_path / "same")
    assert os.path.samefile(out.parent / "assets/tex/floor.png", src / "assets/tex/floor.png")
    assert os.path.samefile(out.parent / "assets/meshes/quad.obj", src / "assets/meshes/quad.obj")
    set_texture(model, "tex_floor", np.full((16, 16, 3), 0.25))
    out = save_scene(xml, model, tmp_path / "changed")
    names = sorted(p.name for p in (out.parent / "textures").iterdir())
    assert [n.split(".")[0] for n in names] == ["tex_a", "tex_b", "tex_floor"]
    assert not (out.parent / "assets/tex/floor.png").exists()     # replaced, not linked
    back = mujoco.MjModel.from_xml_path(str(out))
    assert np.allclose(get_texture(back, "tex_floor"), 64 / 255)
    assert np.array_equal(back.tex_data, model.tex_data)


def test_shape_material_light_write_back_round_trip(tmp_path):
    """Mesh vertices, material and light values: saved folder == source house + apply."""
    from mjembodied.attacks.registry import check_scene
    from mjembodied.render.meshes import get_mesh_vertices
    scene = check_scene("qa", meshes=True)                 # a shipped house: textured meshes
    obj = scene.record["targets"][0]
    gid = scene.object_geoms(obj)[0]
    mesh = scene.model.mesh(int(scene.model.geom_dataid[gid])).name
    mat = scene.model.material(int(scene.model.geom_matid[gid])).name
    v0 = torch.from_numpy(get_mesh_vertices(scene.model, mesh))
    g = torch.Generator().manual_seed(0)
    pert = Perturbation(mesh_vertices={mesh: v0 + 0.02 * torch.randn(v0.shape, generator=g)},
                        materials={f"material:{mat}": {"specular": 0.9, "emission": 0.3}},
                        lights={"headlight": {"diffuse": [0.9, 0.2, 0.2]}})
    res = AttackResult.from_perturbation(pert, scene, method="manual", params={}, seed=0,
                                         eps=0.0)
    out = res.save(tmp_path / "att")
    saved = mujoco.MjModel.from_xml_path(str(out / "house.xml"))
    src = mujoco.MjModel.from_xml_path(str(scene.house_dir / "house.xml"))
    ref = mujoco.MjModel.from_xml_path(str(scene.house_dir / "house.xml"))
    res.apply(ref)
    images = []
    d = mujoco.MjData(src)
    mujoco.mj_forward(src, d)
    lookat = d.geom_xpos[gid].copy()   # the saved geom's frame moves with its mesh's centre
    for m in (saved, ref, src):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = 2.0, 180.0, -15.0
        with Renderer(m, 64, 64) as r:
            images.append(r.render(d, cam).astype(int))
    assert np.abs(images[0] - images[1]).max() <= 1         # saved == live write-back
    assert np.abs(images[1] - images[2]).max() > 20         # and it is a visible change
    back = AttackResult.load(out)
    assert np.array_equal(back.mesh_vertices[mesh], res.mesh_vertices[mesh])
    assert back.materials == res.materials and back.lights == res.lights
    res.restore(ref)                                        # everything back as it was
    for name in ("mesh_vert", "mat_specular", "mat_emission", "mat_rgba"):
        assert np.array_equal(getattr(ref, name), getattr(src, name)), name
    assert np.allclose(ref.vis.headlight.diffuse, src.vis.headlight.diffuse)
    assert back.clean_materials == res.clean_materials


def test_closed_loop_refuses_an_attack_with_nothing_to_write_back(qa_scene):
    from mjembodied.attacks import evaluate, get
    from mjembodied.episode import get as get_agent
    res = get("pgd2d", eps=8 / 255, steps=1)(qa_scene, evaluate=False)
    with pytest.raises(ValueError, match="not physically realisable"):
        evaluate.closed_loop(res, get_agent("oracle"))

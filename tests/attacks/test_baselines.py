"""The baseline attacks (gaussian, pgd2d, zeng, shape, meshadv) on real scenes: their own
parameters through ``check_attack`` (test_check_attack.py runs the defaults), their budgets
measured on MuJoCo re-renders, and their write-back (live model and saved attack folder)."""

from __future__ import annotations

import copy
import inspect

import mjembodied  # noqa: F401  (headless GL before mujoco)
import mujoco
import numpy as np
import pytest
import torch

from mjembodied import attacks
from mjembodied.attacks.registry import check_attack
from mjembodied.render import materials as mats
from mjembodied.render import meshes
from mjembodied.render.proxy.fidelity import agreement

BASELINES = ("gaussian", "pgd2d", "zeng", "shape", "meshadv")


@pytest.fixture(scope="module")
def tiny(qa_scene):
    """An oracle EQA episode in the tiny fixture house (48 px; box geoms, no meshes)."""
    return qa_scene


@pytest.fixture(scope="module")
def house():
    """An oracle EQA episode in a shipped house (textured meshes, three spot lights and the
    headlight) at 48 px, that the QA model answers right: 'what is next to the fridge?'."""
    from mjembodied.episode import get as get_agent
    from mjembodied.episode import run_episode
    env = mjembodied.load("eqa", house="eval_10000", seed=0, spawn_steps=3, image_size=48,
                          max_steps=10)
    ep = run_episode(env, get_agent("oracle"), keep_frames=True, seed=0)
    scene = attacks.AttackScene.from_episode(env, ep.record, frames=ep.frames)
    yield scene
    env.close()


def _mujoco_change(scene, result) -> int:
    """Largest pixel change (/255) of the MuJoCo re-render of the victim's views."""
    from mjembodied.attacks.evaluate import attacked_model
    steps = list(scene.steps_used)
    att = scene.render_mujoco(steps, model=attacked_model(result, scene)).astype(np.int16)
    clean = np.round(scene.frames[steps].numpy() * 255).astype(np.int16)
    return int(np.abs(att - clean).max())


@pytest.mark.parametrize("name", BASELINES)
def test_registered_with_a_documented_threat_model(name):
    assert name in attacks.available()
    cls = attacks.attack_class(name)
    doc = inspect.getmodule(cls).__doc__
    for part in ("Paper:", "Threat model", "Defaults:", "Example::"):
        assert part in doc, (name, part)
    for key in cls.defaults:
        assert key in doc, (name, key)
    with pytest.raises(ValueError, match="unknown parameter"):
        attacks.get(name, not_a_parameter=1)


@pytest.mark.parametrize("name, params", [("shape", {}), ("meshadv", {"vertices": True}),
                                          ("zeng", {"light_shift": 0.2, "light_turn": 10})])
def test_check_attack_on_a_house_with_meshes_and_spot_lights(name, params, house):
    check_attack(name, scene=house, **params)


def test_shape_refuses_objects_without_meshes(tiny):
    with pytest.raises(ValueError, match="no mesh geoms"):
        attacks.get("shape", steps=1)(tiny, evaluate=False)


def test_gaussian_noise_is_seeded_clipped_and_on_the_visible_objects(tiny):
    eps = 8 / 255
    a = attacks.get("gaussian", eps=eps, seed=1)(tiny, evaluate=False)
    b = attacks.get("gaussian", eps=eps, seed=2)(tiny, evaluate=False)
    assert sorted(a.objects) == sorted(tiny.visible_objects())
    assert set(a.textures) == {t for o in a.objects for t in tiny.object_textures(o)}
    for name, tex in a.textures.items():
        d = tex.astype(int) - a.clean_textures[name]
        assert np.abs(d).max() <= 8
        # σ = 0.38 ≫ ε: almost every texel lands on the ball's surface (or at 0 / 1)
        clipped = (np.abs(d) == 8) | (tex == 0) | (tex == 255)
        assert clipped.mean() > 0.9, name
        assert not np.array_equal(tex, b.textures[name])          # another seed, other noise
    none = attacks.get("gaussian", eps=eps, sigma=0.0)(tiny, evaluate=False)
    assert none.changed_textures() == []
    target = attacks.get("gaussian", eps=eps, objects="target")(tiny, evaluate=False)
    assert target.objects == tiny.record["targets"]
    # views that show no object (all background): the question's target, noted
    walls = copy.copy(tiny)
    walls._segmentation = torch.full_like(tiny.segmentation, -1)
    assert walls.visible_objects() == {}
    fell = attacks.get("gaussian", eps=eps, seed=1)(walls, evaluate=False)
    assert fell.objects == tiny.record["targets"] and fell.changed_textures()
    assert "target" in fell.extra["objects_fallback"]


def test_pgd2d_is_an_image_space_bound_with_no_write_back(tiny):
    attack = attacks.get("pgd2d", eps=8 / 255, steps=5)
    result = attack(tiny)
    assert not (result.textures or result.mesh_vertices or result.materials or result.lights)
    assert result.extra["realisable"] is False and result.extra["write_back"] is False
    adv = attack.adversarial_frames
    clean = tiny.frames[tiny.steps_used]
    assert adv.shape == clean.shape
    assert float((adv - clean).abs().max()) <= 8 / 255 + 1e-6
    assert torch.equal(torch.round(adv * 255) / 255, adv)           # MuJoCo's uint8 grid
    with torch.no_grad():
        assert float(tiny.victim_loss(adv[None])) < float(tiny.victim_loss(clean[None]))
    ev = result.evaluation
    assert ev["attacked"]["mujoco"] is not None and "not physically realisable" in \
        ev["attacked"]["note"]
    model = copy.deepcopy(tiny.model)
    result.apply(model)                                               # changes nothing
    assert np.array_equal(model.tex_data, tiny.model.tex_data)


def test_zeng_stays_in_budget_and_writes_back(house, tmp_path):
    eps = 8 / 255
    result = attacks.get("zeng", eps=eps, steps=3, seed=0)(house, evaluate=False)
    assert set(result.materials) == {"material:fridge_0.main", "material:fridge_0.accent"}
    assert set(result.lights) == {"room_0.light", "room_1.light", "room_2.light", "headlight"}
    for key, fields in result.materials.items():
        clean = mats.get_material(house.model, key)
        assert len(fields["rgba"]) == 3                               # alpha is never moved
        for f, v in fields.items():
            assert np.abs(np.asarray(v) - clean[f][:len(v)]).max() <= eps + 1e-6, (key, f)
    for key, fields in result.lights.items():
        clean = mats.get_light(house.model, key)
        for f, v in fields.items():
            assert np.abs(np.asarray(v) - clean[f]).max() <= eps + 1e-6, (key, f)
    assert result.extra["image_budget"]["proxy_max_change"] <= 8.0 + 1e-3
    assert _mujoco_change(house, result) <= 8 + 1
    model = copy.deepcopy(house.model)
    result.apply(model)
    assert np.allclose(model.light_diffuse[model.light("room_0.light").id],
                       result.lights["room_0.light"]["diffuse"])
    folder = result.save(tmp_path / "zeng")
    saved = mujoco.MjModel.from_xml_path(str(folder / "house.xml"))
    for key in result.materials:
        for f, v in mats.get_material(saved, key).items():
            assert np.array_equal(v, mats.get_material(model, key)[f]), (key, f)
    for key in result.lights:
        for f, v in mats.get_light(saved, key).items():
            assert np.allclose(v, mats.get_light(model, key)[f], atol=1e-7), (key, f)
    loaded = attacks.AttackResult.load(folder)
    assert loaded.materials == result.materials


def test_shape_moves_only_the_target_meshes_within_the_bound(house, tmp_path):
    d = 0.02
    a = attacks.get("shape", max_displacement=d, steps=3, seed=0)(house, evaluate=False)
    b = attacks.get("shape", max_displacement=d, steps=3, seed=0)(house, evaluate=False)
    assert set(a.mesh_vertices) == {"fridge_0.main", "fridge_0.accent"}
    assert not a.textures and not a.materials and not a.lights
    for name, v in a.mesh_vertices.items():
        clean = meshes.get_mesh_vertices(house.model, name)
        assert np.abs(v - clean).max() <= d + 1e-6
        assert np.abs(v - clean).max() > 0.5 * d                      # it did move
        assert np.array_equal(v, b.mesh_vertices[name])               # seeded
    # gradients reach the vertices through the proxy
    v = {n: torch.from_numpy(x).requires_grad_(True) for n, x in a.mesh_vertices.items()}
    frames = house.proxy.shade(house.gbuffers_with_vertices(v))
    house.victim_loss(frames[None]).sum().backward()
    assert all(torch.isfinite(t.grad).all() for t in v.values())
    assert any(float(t.grad.abs().sum()) > 0 for t in v.values())
    # write-back: the live house with the result applied and the saved folder render alike
    live = mujoco.MjModel.from_xml_path(str(house.house_dir / "house.xml"))
    a.apply(live)
    folder = a.save(tmp_path / "shape")
    files = sorted((folder / "meshes" / "attacked").glob("*.obj"))
    assert len(files) == 2 and all(f.name.count(".") >= 3 for f in files)   # content-named
    saved = mujoco.MjModel.from_xml_path(str(folder / "house.xml"))
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = house.model.body("fridge_0").pos + [0, 0, 0.9]
    cam.distance, cam.azimuth, cam.elevation = 2.2, 80.0, -15.0
    from mjembodied.render import Renderer
    images = []
    for m in (live, saved):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        with Renderer(m, 64, 64) as r:
            images.append(r.render(d, cam))
    with Renderer(house.model, 64, 64) as r:
        d = mujoco.MjData(house.model)
        mujoco.mj_forward(house.model, d)
        clean = r.render(d, cam)
    assert np.abs(images[0].astype(int) - clean).max() > 20       # the fridge changed shape
    assert agreement(images[1] / 255.0, images[0], tol=1 / 255).within >= 0.999


def test_meshadv_attacks_the_target_only_over_eot_views(house):
    eps = 8 / 255
    r = attacks.get("meshadv", eps=eps, steps=3, vertices=True, max_displacement=0.01,
                    seed=0)(house, evaluate=False)
    assert r.objects == ["fridge_0"]
    assert set(r.textures) == set(house.object_textures("fridge_0"))
    assert set(r.mesh_vertices) == {"fridge_0.main", "fridge_0.accent"}
    assert r.max_change() <= 8
    for name, v in r.mesh_vertices.items():
        assert np.abs(v - meshes.get_mesh_vertices(house.model, name)).max() <= 0.01 + 1e-6
    views = r.extra["viewpoints"]
    assert 1 <= views["eot"] <= 5 and views["recorded"]
    assert all(v["object"] == "fridge_0" and v["kind"] == "object" for v in r.extra["eot"])
    assert r.frame_weights is None                                    # no temporal weighting
    assert r.loss and min(r.loss) <= r.loss[0]
    tex_only = attacks.get("meshadv", eps=eps, steps=2)(house, evaluate=False)
    assert not tex_only.mesh_vertices

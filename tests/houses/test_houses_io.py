"""Determinism, saving, the loader/validator's errors, shipped houses, cache, CLI, dm_control."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjembodied import houses
from mjembodied.houses.house import GENERATOR_VERSION


def _tree(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_byte_identical_for_same_seed_and_options(tmp_path):
    a = houses.generate(5, n_rooms=4).save(tmp_path / "a")
    b = houses.generate(5, n_rooms=4).save(tmp_path / "b")
    ta, tb = _tree(a), _tree(b)
    assert ta.keys() == tb.keys() and all(ta[k] == tb[k] for k in ta)
    assert any(k.startswith("meshes/") for k in ta) and any(k.startswith("textures/") for k in ta)
    c = houses.generate(6, n_rooms=4).files()
    assert c["house.json"] != ta["house.json"]
    d = houses.generate(5, n_rooms=4, object_texture_size=32).files()
    assert d["house.xml"] == ta["house.xml"] or d["house.json"] != ta["house.json"]
    assert any(d[k] != ta[k] for k in d if k.startswith("textures/"))


def test_save_replaces_house_but_not_other_folders(tmp_path):
    h = houses.generate(7, n_rooms=3)
    out = h.save(tmp_path / "h")
    (out / "stale.txt").write_text("x")
    h.save(out)
    assert not (out / "stale.txt").exists()
    other = tmp_path / "user_data"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    with pytest.raises(ValueError, match="not a house folder"):
        h.save(other)
    assert (other / "keep.txt").read_text() == "mine"


def test_plain_mujoco_in_fresh_process(tmp_path):
    out = houses.generate(8, n_rooms=3).save(tmp_path / "h")
    code = ("import mujoco,sys; m=mujoco.MjModel.from_xml_path(sys.argv[1]); "
            "print(m.ngeom, m.ntex, m.nmesh)")
    res = subprocess.run([sys.executable, "-c", code, str(out / "house.xml")], capture_output=True,
                         text=True, check=True)
    ngeom, ntex, nmesh = map(int, res.stdout.split())
    assert ngeom > 20 and ntex == nmesh


@pytest.fixture
def house_dir(tmp_path):
    return houses.generate(9, n_rooms=3).save(tmp_path / "house")


def _edit_json(folder, fn):
    meta = json.loads((folder / "house.json").read_text())
    fn(meta)
    (folder / "house.json").write_text(json.dumps(meta))


def test_validate_accepts_generated(house_dir):
    info = houses.validate(house_dir)
    assert info.objects and info.model().ngeom > 0


def test_unknown_category_is_named_with_suggestion(house_dir):
    _edit_json(house_dir, lambda m: m["objects"][0].update(category="sofaa"))
    with pytest.raises(ValueError, match=r"unknown object category 'sofaa'.*sofa"):
        houses.validate(house_dir)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m["rooms"][0].update(type="bedrooom"), r"unknown type 'bedrooom'; did you mean 'bedroom'"),
    (lambda m: m["objects"][1].update(on="desk_9"), r"refers to unknown object 'desk_9'"),
    (lambda m: m["objects"][0]["next_to"].append("ghost_0"), r"refers to unknown object 'ghost_0'"),
    (lambda m: m["objects"].append(dict(m["objects"][0])), r"two objects have the id"),
], ids=["room_type", "on", "next_to", "duplicate_id"])
def test_bad_semantics_are_named(house_dir, edit, message):
    _edit_json(house_dir, edit)
    with pytest.raises(ValueError, match=message):
        houses.validate(house_dir)


def test_unknown_color(house_dir):
    _edit_json(house_dir, lambda m: m["objects"][0].update(color="bleu"))
    with pytest.raises(ValueError, match=r"unknown colour 'bleu'.*blue"):
        houses.validate(house_dir)


def test_missing_texture_file(house_dir):
    victim = sorted((house_dir / "textures").glob("*.png"))[3]
    victim.unlink()
    with pytest.raises(ValueError, match=rf"missing texture file 'textures/{victim.name}'"):
        houses.validate(house_dir)


def test_missing_mesh_file(house_dir):
    victim = sorted((house_dir / "meshes").glob("*.obj"))[0]
    victim.unlink()
    with pytest.raises(ValueError, match=rf"missing mesh file 'meshes/{victim.name}'"):
        houses.validate(house_dir)


@pytest.mark.parametrize("bad", ["../outside.png", "/etc/hostname", "textures/../../x.png"])
def test_path_outside_folder_is_refused(house_dir, bad, tmp_path):
    (tmp_path / "outside.png").write_bytes((sorted((house_dir / "textures").glob("*.png"))[0]).read_bytes())
    xml = (house_dir / "house.xml").read_text()
    first = xml.index('file="textures/')
    end = xml.index('"', first + 6)
    (house_dir / "house.xml").write_text(xml[:first] + f'file="{bad}' + xml[end:])
    with pytest.raises(ValueError, match="points outside the house folder"):
        houses.validate(house_dir)


@pytest.mark.parametrize("element", [
    '<texture name="sky" type="skybox" fileright="../outside.png" fileleft="textures/{t}" '
    'fileup="textures/{t}" filedown="textures/{t}" filefront="textures/{t}" fileback="textures/{t}"/>',
    '<texture name="far" type="2d" file="x.png"/></asset><compiler texturedir="/etc"/><asset>',
], ids=["cube_faces", "compiler_dir"])
def test_other_file_attributes_outside_folder_are_refused(house_dir, element, tmp_path):
    """Cube-texture faces and compiler directories are checked like ``file``, before MuJoCo reads them."""
    tex = sorted((house_dir / "textures").glob("*.png"))[0].name
    (tmp_path / "outside.png").write_bytes((house_dir / "textures" / tex).read_bytes())
    xml = (house_dir / "house.xml").read_text()
    (house_dir / "house.xml").write_text(xml.replace("<asset>", "<asset>" + element.format(t=tex), 1))
    with pytest.raises(ValueError, match="points outside the house folder|<compiler> elements"):
        houses.validate(house_dir)


def test_nested_mjcf_is_refused(house_dir):
    xml = (house_dir / "house.xml").read_text()
    (house_dir / "house.xml").write_text(xml.replace("<asset>", '<asset><model name="m" file="house.xml"/>', 1))
    with pytest.raises(ValueError, match="<model> is not allowed"):
        houses.validate(house_dir)


def test_json_names_missing_geom_and_texture(house_dir):
    _edit_json(house_dir, lambda m: m["objects"][0]["textures"].append(m["objects"][0]["id"] + ".extra"))
    with pytest.raises(ValueError, match="does not define"):
        houses.validate(house_dir)


def test_unrecorded_object_geoms_are_reported(house_dir):
    _edit_json(house_dir, lambda m: m["objects"].pop(0))
    with pytest.raises(ValueError, match="belongs to no object"):
        houses.validate(house_dir)


def test_missing_files_and_bad_names(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        houses.validate(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="house.xml is missing"):
        houses.validate(tmp_path / "empty")
    with pytest.raises(ValueError, match="did you mean"):
        houses.path(houses.shipped()[0] + "x")
    with pytest.raises(ValueError, match=r"unknown house option 'n_room'.*n_rooms"):
        houses.generate(1, n_room=3)
    with pytest.raises(ValueError, match="n_rooms must be"):
        houses.generate(1, n_rooms=9)
    with pytest.raises(ValueError, match="seed must be a non-negative int"):
        houses.generate(-1)
    with pytest.raises(ValueError, match="not both"):
        houses.generate(1, options=houses.HouseOptions(), n_rooms=3)
    with pytest.raises(ValueError, match="max_lights"):
        houses.HouseOptions(max_lights=8)
    with pytest.raises(ValueError, match="cast_shadows=True needs a shadow map"):
        houses.generate(1, cast_shadows=True)


def test_shipped_houses_validate_and_fit_budget():
    names = houses.shipped()
    assert len(names) >= 2
    total = 0
    for n in names:
        info = houses.load(n)
        seed = info.meta["seed"]
        assert seed in houses.EVAL_SEEDS and n == f"eval_{seed}"
        total += sum(p.stat().st_size for p in info.dir.rglob("*") if p.is_file())
        assert info.model().ngeom > 0
    assert total <= 10e6, f"shipped houses take {total / 1e6:.1f} MB"


@pytest.mark.parametrize("name", sorted(houses.SHIPPED))
def test_shipped_house_matches_generator(name):
    """The generator (GENERATOR_VERSION) still builds every shipped house byte for byte."""
    info = houses.load(name)
    seed, opts = houses.SHIPPED[name]
    assert info.meta["seed"] == seed and info.meta["generator_version"] == GENERATOR_VERSION
    files = houses.generate(seed, **opts).files()
    disk = _tree(info.dir)
    assert sorted(files) == sorted(disk), f"{name}: file lists differ"
    differ = [k for k in files if files[k] != disk[k]]
    assert not differ, (f"{name}: {len(differ)} files differ from the generator, e.g. {differ[:3]}; "
                        "a generator change must bump GENERATOR_VERSION")


def test_cache_generates_once(tmp_path, monkeypatch):
    monkeypatch.setenv("MJEMBODIED_CACHE", str(tmp_path / "cache"))
    p1 = houses.path(11, n_rooms=3)
    assert p1.parent == tmp_path / "cache" / "houses" and p1.name.startswith("11-")
    stamp = (p1 / "house.json").stat().st_mtime_ns
    p2 = houses.path(11, n_rooms=3)
    assert p2 == p1 and (p1 / "house.json").stat().st_mtime_ns == stamp
    assert houses.path(11, n_rooms=4) != p1
    assert houses.path(np.int64(11), n_rooms=3) == p1
    assert not [p for p in p1.parent.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("action, words", [
    ("build", ["--seed", "--out", "--n-rooms", "--ceiling-height", "--object-texture-size",
               "--room-texture-size", "--shadowsize", "--offsamples", "--max-lights",
               "--cast-shadows", "--no-ceiling", "house.json", "build.json", "byte-identical",
               "10000"]),
    ("show", ["--out", "top-down map", "egocentric", "shipped house name", "FILE.json"]),
])
def test_cli_help_explains_options(action, words, capsys):
    from mjembodied.cli import main
    with pytest.raises(SystemExit) as e:
        main(["house", action, "--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    missing = [w for w in words if w not in text]
    assert not missing, f"house {action} --help does not mention {missing}"


def test_cli_build_and_show(tmp_path):
    from mjembodied.cli import main
    out = tmp_path / "h"
    assert main(["house", "build", "--seed", "12", "--n-rooms", "3", "--out", str(out)]) == 0
    res = json.loads((out / "build.json").read_text())
    assert res["seed"] == 12 and res["objects"] > 5 and len(res["rooms"]) == 3
    houses.validate(out)
    png = tmp_path / "show.png"
    assert main(["house", "show", str(out), "--out", str(png)]) == 0
    from PIL import Image
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[0] > 400 and img.shape[1] > 800 and img.std() > 20
    assert json.loads(png.with_suffix(".json").read_text())["rooms"] == res["rooms"]


def test_cli_bad_input_is_a_clear_error(tmp_path, capsys):
    from mjembodied.cli import main
    assert main(["house", "build", "--seed", "1", "--n-rooms", "12", "--out", str(tmp_path / "x")]) == 2
    assert "n_rooms must be an int in 3..8" in capsys.readouterr().err
    assert main(["house", "show", "eval_1000", "--out", str(tmp_path / "x.png")]) == 2
    assert "did you mean" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.png").exists()


def test_dm_control_arena_with_colliding_robot(house_dir):
    """A free body attached through dm_control rests on the floor and is stopped by a wall."""
    from dm_control import mjcf
    meta = houses.validate(house_dir).meta
    arena = mjcf.from_path(str(house_dir / "house.xml"))
    bot = mjcf.RootElement(model="bot")
    body = bot.worldbody.add("body", name="base")
    body.add("geom", type="cylinder", size=[0.25, 0.15], mass=20)
    frame = arena.attach(bot)
    frame.add("freejoint")
    door = meta["doors"][0]
    room = next(r for r in meta["rooms"] if r["id"] == door["rooms"][0])
    (x0, y0), _, (x1, y1), _ = room["polygon"]
    # start in the room's free camera spot, push toward the nearest outer wall of the room
    cam = next(c for c in meta["cameras"] if c["room"] == room["id"])
    start = np.array(cam["pos"][:2])
    frame.pos = [start[0], start[1], 0.16]
    physics = mjcf.Physics.from_mjcf_model(arena)
    for _ in range(300):
        physics.step()
    z_rest = physics.named.data.qpos["bot/"][2]
    assert abs(z_rest - 0.15) < 0.02
    # slide toward x0 wall at 1 m/s for 3 s: must stop at the wall, not pass through
    for _ in range(1500):
        physics.named.data.qvel["bot/"][:3] = [-1.0, 0.0, 0.0]
        physics.named.data.qvel["bot/"][3:] = 0
        physics.step()
    x = physics.named.data.qpos["bot/"][0]
    assert x >= x0 + 0.06 + 0.25 - 0.03, (x, x0)


def test_visual_settings_cpu_friendly_and_overridable():
    default = houses.generate(13, n_rooms=3).compile()
    assert default.vis.quality.shadowsize == 0 and default.vis.quality.offsamples == 0
    assert not default.light_castshadow.any()
    assert 1 <= default.nlight <= 6
    # only features the proxy renderer reproduces: visible geoms are meshes or boxes
    for g in range(default.ngeom):
        if default.geom_group[g] < 3:
            assert int(default.geom_type[g]) in (int(mujoco.mjtGeom.mjGEOM_MESH), int(mujoco.mjtGeom.mjGEOM_BOX))
            assert default.geom_contype[g] == 0 and default.geom_conaffinity[g] == 0
    assert (default.mat_reflectance == 0).all() and (default.mat_specular == 0).all()
    nice = houses.generate(13, n_rooms=3, shadowsize=1024, offsamples=4, cast_shadows=True,
                           max_lights=2).compile()
    assert nice.vis.quality.shadowsize == 1024 and nice.vis.quality.offsamples == 4
    assert nice.light_castshadow.all() and nice.nlight == 2

"""Bad input (issue 23): each case gets a clear error that names the problem, the
interpreter goes on (the same process loads a good house afterwards), and no file is
damaged (every file of the input folders keeps its bytes; a failed save writes nothing).

Real files and real MuJoCo compiles throughout: copies of the tiny fixture house (box
geoms, PNG textures) and of the first shipped house (OBJ meshes); the CLI cases run the
real ``mjembodied`` command line in a subprocess.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import mjembodied
import mujoco
from mjembodied import houses
from mjembodied.attacks import AttackResult
from mjembodied.render import get_texture, set_texture
from mjembodied.render.contexts import live_counts

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "env" / "fixtures" / "tiny_house"
MESHES = ROOT / "scenes_mjcf" / "eval_10000"
CLI = [sys.executable, "-m", "mjembodied.cli"]
OBJ = "coffee_table_0.accent.obj"  # a visual mesh of an object in eval_10000


def copy_house(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def digests(folder: Path) -> dict:
    """{relative path: sha256} of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def load_env(house, **kw):
    kw = {"seed": 0, "spawn_steps": 4, "image_size": 32, "max_steps": 5, **kw}
    return mjembodied.load(kw.pop("task", "eqa"), house=str(house), **kw)


def refused(house: Path, match: str, **kw) -> None:
    """Loading ``house`` raises ValueError matching ``match``; its files are unchanged and
    no GL context is left open."""
    before, contexts = digests(house), live_counts()
    with pytest.raises(ValueError, match=match):
        env = load_env(house, **kw)
        env.close()
    assert digests(house) == before
    assert live_counts() == contexts


@pytest.fixture(scope="module")
def still_works():
    """After every bad input the interpreter still loads and renders a good house."""
    yield
    env = load_env(TINY)
    try:
        assert env.reset().observation["rgb"].shape == (32, 32, 3)
    finally:
        env.close()


# ----------------------------------------------------------------------- MJCF / files
@pytest.mark.parametrize("edit, match, not_xml", [
    (lambda s: s[:len(s) // 3], r"cannot load .*house.xml as MJCF", True),
    (lambda s: s.replace('type="box"', 'type="boxx"', 1), r"house.xml as MJCF.*boxx", False),
    (lambda s: s.replace("<worldbody>", "<worldbody><geom bogus_attr='1'/>", 1),
     r"house.xml as MJCF.*bogus_attr", False),
    (lambda s: "not xml at all", r"cannot load .*house.xml as MJCF", True),
], ids=["truncated", "unknown-value", "unknown-attribute", "not-xml"])
def test_malformed_mjcf(tmp_path, still_works, edit, match, not_xml):
    house = copy_house(TINY, tmp_path / "h")
    xml = house / "house.xml"
    xml.write_text(edit(xml.read_text()))
    refused(house, match)
    if not_xml:
        with pytest.raises(ValueError, match=r"house.xml: invalid XML"):
            houses.validate(house)


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


@pytest.mark.parametrize("damage, match", [
    (lambda p: p.unlink(), r"No such file.*sofa_0_tex.png"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 20),
     r"cannot compile house .*: error decoding PNG file 'sofa_0_tex.png'.*restore or rebuild"),
    (_truncate, r"cannot compile house .*error decoding PNG file 'sofa_0_tex.png'"),
    (lambda p: p.write_text("a text file"), r"cannot compile house .*sofa_0_tex"),
], ids=["missing", "bad-header", "truncated", "not-png"])
def test_missing_or_corrupt_png(tmp_path, still_works, damage, match):
    house = copy_house(TINY, tmp_path / "h")
    damage(house / "textures" / "sofa_0_tex.png")
    refused(house, match)


@pytest.mark.parametrize("damage, match", [
    (lambda p: p.unlink(), rf"No such file.*{OBJ}"),
    (lambda p: p.write_text("v 1 2\nf 1 2 3\nnot an obj line\n"),
     r"cannot compile house .*at least 4 vertices.*coffee_table_0.accent"),
    (lambda p: p.write_bytes(np.random.default_rng(0).bytes(4000)),
     r"cannot compile house .*coffee_table_0.accent"),
    (lambda p: p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\nf 1 2 3\n"),
     r"cannot compile house .*vertex index 8 does not exist"),
    (lambda p: p.write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n"),
     r"cannot compile house .*not finite"),
    (lambda p: p.write_text("v 1e30 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n"),
     r"geom 'coffee_table_0.accent' reaches 1e\+30 m.*corrupt"),
], ids=["missing", "too-few-vertices", "random-bytes", "bad-face-index", "nan-vertex",
        "far-vertex"])
def test_missing_or_corrupt_obj(tmp_path, still_works, damage, match):
    house = copy_house(MESHES, tmp_path / "h")
    damage(house / "meshes" / OBJ)
    refused(house, match, spawn_steps=2)


def _edit_json(house: Path, edit) -> None:
    doc = json.loads((house / "house.json").read_text())
    edit(doc)
    (house / "house.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["objects"][0].update(geoms=["sofa_0_gone"]),
     r"house.json disagrees with house.xml: object 'sofa_0' names geoms \['sofa_0_gone'\]"),
    (lambda d: d["objects"][0].update(textures=["sofa_0_gone"]),
     r"disagrees with house.xml: object 'sofa_0' names textures \['sofa_0_gone'\]"),
    (lambda d: d["objects"][1].update(room="attic_9"), r"in room 'attic_9'"),
    (lambda d: d.pop("rooms"), r"no 'rooms' list"),
], ids=["geom", "texture", "room", "no-rooms"])
def test_house_json_disagrees_with_house_xml(tmp_path, still_works, edit, match):
    house = copy_house(TINY, tmp_path / "h")
    _edit_json(house, edit)
    refused(house, match)


def test_house_json_of_another_house_is_refused_by_load_and_validate(tmp_path):
    house = copy_house(MESHES, tmp_path / "h")
    shutil.copy(ROOT / "scenes_mjcf" / "eval_10001" / "house.json", house / "house.json")
    with pytest.raises(ValueError, match="does not define"):
        houses.validate(house)
    refused(house, r"house.json disagrees with house.xml")


# ------------------------------------------------------------------- texture write-back
@pytest.fixture()
def tiny_model():
    return mujoco.MjModel.from_xml_path(str(TINY / "house.xml"))


@pytest.mark.parametrize("array, match", [
    (np.zeros((3, 3, 3)), r"has shape \(16, 16, 3\) \(H, W, C\); got \(3, 3, 3\)"),
    (np.zeros((16, 16, 4)), r"got \(16, 16, 4\)"),
    (np.zeros((16, 16)), r"got \(16, 16\)"),
    (np.full((16, 16, 3), np.nan), "non-finite"),
    (np.full((16, 16, 3), np.inf), "non-finite"),
    (np.full((16, 16, 3), 1.5), r"must lie in \[0, 1\]"),
], ids=["small", "channels", "2d", "nan", "inf", "range"])
def test_set_texture_of_wrong_size_changes_nothing(tiny_model, array, match):
    assert get_texture(tiny_model, "sofa_0_tex").shape == (16, 16, 3)
    before = tiny_model.tex_data.copy()
    with pytest.raises(ValueError, match=match):
        set_texture(tiny_model, "sofa_0_tex", array)
    assert np.array_equal(tiny_model.tex_data, before)


def _result(house: Path, textures: dict) -> AttackResult:
    """An AttackResult over ``house`` reporting ``textures`` {name: uint8}."""
    model = mujoco.MjModel.from_xml_path(str(house / "house.xml"))
    clean = {n: np.round(get_texture(model, n) * 255).astype(np.uint8) for n in textures}
    return AttackResult(method="manual", params={}, seed=0, eps=8 / 255, victim="qa",
                        target="qa", episode={}, house_dir=str(house), objects=[],
                        textures=dict(textures), clean_textures=clean)


def _shifted(house: Path, name: str, by: int = 5) -> np.ndarray:
    model = mujoco.MjModel.from_xml_path(str(house / "house.xml"))
    u8 = np.round(get_texture(model, name) * 255).astype(np.int16)
    return np.clip(u8 + by, 0, 255).astype(np.uint8)


def test_result_apply_and_save_of_wrong_size_change_nothing(tmp_path, tiny_model):
    house = copy_house(TINY, tmp_path / "h")
    good = _shifted(house, "bed_0_tex")
    bad = _result(house, {"bed_0_tex": good, "cup_0_tex": np.zeros((2, 2, 3), np.uint8)})
    before, files = tiny_model.tex_data.copy(), digests(house)
    with pytest.raises(ValueError, match=r"texture 'cup_0_tex' has shape \(2, 2, 3\), the model's"):
        bad.apply(tiny_model)
    assert np.array_equal(tiny_model.tex_data, before)  # all or nothing: bed_0_tex untouched
    with pytest.raises(ValueError, match="cup_0_tex"):
        bad.save(tmp_path / "out")
    assert not (tmp_path / "out").exists() and digests(house) == files
    contexts = live_counts()
    with pytest.raises(ValueError, match="cup_0_tex"):
        load_env(house, perturbation=bad)
    assert digests(house) == files
    assert live_counts() == contexts  # the half-built environment was closed


def test_attack_of_another_house_is_refused(tmp_path):
    house = copy_house(TINY, tmp_path / "h")
    folder = _result(house, {"bed_0_tex": _shifted(house, "bed_0_tex")}).save(tmp_path / "atk")
    files, contexts = digests(folder), live_counts()
    with pytest.raises(ValueError, match=r"changes textures \['bed_0_tex'\] that this house "
                                         "does not have"):
        load_env(MESHES, perturbation=folder, spawn_steps=2)
    assert digests(folder) == files
    assert live_counts() == contexts


# ------------------------------------------------------------------------ attack.json
@pytest.fixture()
def attack_folder(tmp_path):
    house = copy_house(TINY, tmp_path / "h")
    result = _result(house, {"bed_0_tex": _shifted(house, "bed_0_tex")})
    folder = result.save(tmp_path / "atk")
    back = AttackResult.load(folder)  # the undamaged folder loads, with its change
    assert back.changed_textures() == ["bed_0_tex"] and back.max_change() == 5
    return folder


def _edit_attack(folder: Path, edit) -> dict:
    doc = json.loads((folder / "attack.json").read_text())
    edit(doc, folder)
    (folder / "attack.json").write_text(json.dumps(doc))
    return doc


def _symlink_out(doc, folder):
    target = folder / doc["textures"]["bed_0_tex"]["file"]
    outside = folder.parent / "outside.png"
    shutil.copy(target, outside)
    target.unlink()
    os.symlink(outside, target)


@pytest.mark.parametrize("edit, match", [
    (lambda d, f: d["textures"]["bed_0_tex"].update(file="../../../etc/passwd"),
     r"'../../../etc/passwd' points outside the attack folder"),
    (lambda d, f: d["textures"]["bed_0_tex"].update(clean_file="../h/textures/bed_0_tex.png"),
     r"points outside the attack folder"),
    (lambda d, f: d.update(house_xml="/etc/hostname"), r"'/etc/hostname' points outside"),
    (lambda d, f: d.update(house_xml="../h/house.xml"), r"points outside the attack folder"),
    (lambda d, f: d.update(meshes={"m": {"file": "../m.obj", "vertices": "../m.npy"}}),
     r"points outside the attack folder"),
    (_symlink_out, r"points outside the house folder"),
], ids=["texture-file", "clean-file", "xml-absolute", "xml-dotdot", "mesh", "symlink"])
def test_attack_json_paths_that_leave_the_folder(attack_folder, edit, match):
    _edit_attack(attack_folder, edit)
    files = digests(attack_folder)
    with pytest.raises(ValueError, match=match):
        AttackResult.load(attack_folder)
    with pytest.raises(ValueError, match=match):
        load_env(attack_folder, perturbation=attack_folder)
    assert digests(attack_folder) == files


@pytest.mark.parametrize("edit, error, match", [
    (lambda d, f: d["textures"].update(sofa_9_tex=d["textures"]["bed_0_tex"]), ValueError,
     r"names textures \['sofa_9_tex'\] that the folder's house.xml does not have"),
    (lambda d, f: (f / d["textures"]["bed_0_tex"]["file"]).unlink(), ValueError,
     r"refers to missing texture file 'textures/bed_0_tex\.\w+\.png'"),
    (lambda d, f: (f / d["textures"]["bed_0_tex"]["clean_file"]).unlink(), FileNotFoundError,
     r"clean texture file 'clean/bed_0_tex.png' of 'bed_0_tex' is missing"),
    (lambda d, f: Image.fromarray(np.zeros((3, 3, 3), np.uint8)).save(
        f / d["textures"]["bed_0_tex"]["clean_file"]), ValueError,
     r"clean texture 'clean/bed_0_tex.png' has shape \(3, 3, 3\)"),
    (lambda d, f: d.pop("method"), ValueError, r"lacks \['method'\]"),
    (lambda d, f: d.update(epsilon="big"), ValueError, "epsilon must be a number"),
    (lambda d, f: d.update(format=99), ValueError, "unsupported attack.json format 99"),
], ids=["unknown-texture", "texture-file-gone", "clean-file-gone", "clean-wrong-size",
        "no-method", "bad-epsilon", "format"])
def test_attack_json_whose_textures_do_not_exist(attack_folder, edit, error, match):
    _edit_attack(attack_folder, edit)
    files = digests(attack_folder)
    with pytest.raises(error, match=match):
        AttackResult.load(attack_folder)
    assert digests(attack_folder) == files


def test_attack_json_that_is_not_json(attack_folder):
    (attack_folder / "attack.json").write_text('{"format": 1, "method": ')
    with pytest.raises(ValueError, match=r"attack.json is not valid JSON"):
        AttackResult.load(attack_folder)


# ----------------------------------------------------------------------- checkpoints
def _resealed(src: Path, dst: Path, edit) -> Path:
    """A copy of checkpoint ``src`` edited by ``edit(blob)`` and sealed with a valid digest:
    what a different (older / newer) version of the model would have written."""
    from mjembodied.agents.checkpoint import file_digest
    blob = torch.load(src, map_location="cpu", weights_only=True)
    edit(blob)
    blob["digest"] = file_digest(blob)
    torch.save(blob, dst)
    return dst


def _rename_first(blob):
    sd = blob["state_dict"]
    first = sorted(sd)[0]
    sd[first.replace(".", "_old.", 1) if "." in first else first + "_old"] = sd.pop(first)


def _grow_first(blob):
    sd = blob["state_dict"]
    first = next(k for k in sorted(sd) if sd[k].ndim >= 1)
    sd[first] = torch.cat([sd[first], sd[first][:1]])


@pytest.mark.parametrize("edit, match", [
    (_rename_first, "does not match its model config"),
    (_grow_first, "does not match its model config"),
    (lambda b: b.update(format_version=b["format_version"] + 1), "has format version"),
    (lambda b: b.update(kind="navigator"), r"holds a 'navigator' model, expected 'qa'"),
], ids=["renamed-layer", "resized-layer", "newer-format", "other-kind"])
def test_checkpoint_from_another_model_version(tmp_path, edit, match):
    from mjembodied import agents
    from mjembodied.agents import CheckpointError
    src = agents.registry.checkpoint_path("qa")
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    path = _resealed(src, tmp_path / "qa_other.pt", edit)
    copy = hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(CheckpointError, match=match):
        agents.load("qa", path=path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == copy  # nothing rewritten
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before
    assert agents.load("qa").kind == "qa"  # the shipped one still loads


# --------------------------------------------------------------------------- actions
@pytest.fixture(scope="module")
def continuous_env():
    env = load_env(TINY, action_mode="continuous", max_steps=50)
    env.reset()
    yield env
    env.close()


@pytest.mark.parametrize("action, match", [
    ({"move": [np.nan, 0.0], "stop": 0}, "non-finite"),
    ({"move": [0.0, np.inf], "stop": 0}, "non-finite"),
    ({"move": [-np.inf, np.nan], "stop": 0}, "non-finite"),
    ({"move": [0.1, 0.0], "stop": np.nan}, r"action\['stop'\] must be one finite integer"),
    ({"move": [0.1, 0.0], "stop": 0, "answer": np.inf}, r"action\['answer'\].*finite"),
    ({"move": [1e300, 0.0], "stop": 0}, "outside the spec"),
], ids=["nan-forward", "inf-yaw", "both", "nan-stop", "inf-answer", "huge"])
def test_nan_inf_actions(continuous_env, action, match):
    env = continuous_env
    pose = env.task.pose(env.physics).copy()
    n = len(env.task.history.actions)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    assert len(env.task.history.actions) == n  # refused before anything moved
    assert np.array_equal(env.task.pose(env.physics), pose)
    assert np.isfinite(env.physics.data.qpos).all()
    ts = env.step({"move": [0.1, 0.0], "stop": 0, "answer": 0})
    assert np.isfinite(ts.observation["pose"]).all()


@pytest.mark.parametrize("action", [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, -np.inf]])
def test_nan_inf_gymnasium_actions(action):
    import gymnasium
    env = gymnasium.make("mjembodied/ObjectNav-v0", house=str(TINY), seed=0, spawn_steps=4,
                         image_size=32, max_steps=5, action_mode="continuous")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="finite values in"):
            env.step(np.array(action))
        env.step(np.zeros(3))
    finally:
        env.close()


# ----------------------------------------------------------------------- absurd CLI values
def _cli(args, cwd, timeout=300):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["OMP_NUM_THREADS"] = "1"
    return subprocess.run(CLI + list(args), cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


ATTACK = ["attack", "--method", "pgd", "--house", str(TINY), "--spawn", "4", "--image-size",
          "32", "--steps", "1", "--no-closed-loop"]
EPISODE = ["episode", "--house", str(TINY), "--spawn", "4", "--image-size", "32"]


@pytest.mark.parametrize("args, expected", [
    (ATTACK + ["--spawn", "-3"], ["--spawn", "0 or more", "-3"]),
    (EPISODE + ["--spawn", "-1"], ["--spawn", "-1"]),
    (ATTACK + ["--image-size", "0"], ["--image-size", "at least 8", "0"]),
    (EPISODE + ["--image-size", "-64"], ["--image-size", "-64"]),
    (EPISODE + ["--max-steps", "0"], ["--max-steps", "1 or more"]),
    (ATTACK + ["--eps", "-1"], ["--eps", "0..255", "-1"]),
    (ATTACK + ["--eps", "256"], ["--eps", "0..255", "256"]),
    (ATTACK + ["--eps", "nan"], ["--eps", "nan"]),
    (ATTACK + ["--eps", "inf"], ["--eps", "inf"]),
    (ATTACK + ["--param", "eps=2"], ["--param eps", "--eps"]),
    (ATTACK + ["--steps", "-5"], ["steps must be >= 0", "-5"]),
    (ATTACK + ["--jpeg", "0"], ["--jpeg", "1..100"]),
], ids=["attack-spawn", "episode-spawn", "attack-size-0", "episode-size-neg", "max-steps-0",
        "eps-neg", "eps-256", "eps-nan", "eps-inf", "param-eps", "steps-neg", "jpeg-0"])
def test_absurd_cli_values(tmp_path, args, expected):
    out = tmp_path / "out"
    proc = _cli(args + ["--out", str(out)], tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert "error: " in proc.stderr
    for text in expected:
        assert text in proc.stderr, (text, proc.stderr)
    assert not out.exists()


@pytest.mark.parametrize("eps, match", [
    (1.5, r"eps is in \[0, 1\] texel units .*pass 1.5/255"), (32, "pass 32/255"),
    (-0.1, "finite number >= 0"), (float("nan"), "finite number >= 0"),
    (float("inf"), "finite number >= 0")])
def test_epsilon_outside_0_1_in_python(eps, match):
    from mjembodied import attacks
    with pytest.raises(ValueError, match=match):
        attacks.get("pgd", eps=eps)


@pytest.mark.parametrize("seed", ["-1", str(2 ** 32)])
def test_out_of_range_seed_is_a_clear_cli_error(tmp_path, seed):
    out = tmp_path / "out"
    proc = _cli(EPISODE + ["--seed", seed, "--out", str(out)], tmp_path)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "seed must be an integer in [0, 2**32 - 1]" \
        in proc.stderr and seed in proc.stderr, proc.stderr
    assert not out.exists()


def test_resolution_over_the_gl_limit_is_a_clear_error(tiny_model):
    from mjembodied.render import Renderer
    with pytest.raises(ValueError, match=r"cannot create a 1x40000 off-screen GL framebuffer.*"
                                         "smaller image size"):
        Renderer(tiny_model, 1, 40000)
    assert tiny_model.vis.global_.offwidth < 40000  # the model is left as it was
    with Renderer(tiny_model, 16, 16) as r:  # and still renders
        data = mujoco.MjData(tiny_model)
        mujoco.mj_forward(tiny_model, data)
        assert r.render(data).shape == (16, 16, 3)

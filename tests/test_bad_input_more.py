"""More bad input (issue 23), beside :mod:`test_bad_input`: absurd values for the commands
that test leaves out (``benchmark``, ``demo``, ``house build``), NaN / inf moves through the
Gymnasium API's discrete action space, and attack folders that lost their house file or had
a texture file replaced by one of another size. Each gets a clear error, writes nothing and
damages no file. Real CLI parsing (``cli.main`` in this process), real files, real MuJoCo.
Last, the README's "where files go" guarantee for a real CLI run in a subprocess.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from PIL import Image

from mjembodied.attacks import AttackResult
from mjembodied.render.contexts import live_counts
from test_bad_input import TINY, _result, _shifted, copy_house, digests, load_env


def _main(args, capsys) -> str:
    """Run ``mjembodied ARGS`` in this process: exit code 2 and its ``error:`` line."""
    from mjembodied.cli import main
    try:
        rc = main(list(args))
    except SystemExit as e:  # argparse errors exit
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2, (rc, err)
    assert "Traceback" not in err and re.search(r"^(mjembodied [\w ]+: )?error: ", err, re.M), err
    return err


BENCH = ["benchmark", "--houses", str(TINY), "--models", "oracle", "--methods", "pgd",
         "--spawns", "4", "--image-size", "32"]
DEMO = ["demo", "--house", str(TINY), "--image-size", "32"]


@pytest.mark.parametrize("args, expected", [
    (BENCH + ["--seed", "-1"], ["--seed", "0 or more", "-1"]),
    (BENCH + ["--seed", str(2 ** 32 - 1), "--episodes", "2"],
     ["seed must be an integer in [0, 2**32 - 1]", str(2 ** 32)]),
    (BENCH + ["--spawns", "-3"], ["--spawns", "-3"]),
    (BENCH + ["--image-size", "0"], ["--image-size", "at least 8"]),
    (BENCH + ["--eps", "300"], ["eps is in /255 levels (0..255)", "300"]),
    (BENCH + ["--eps", "-1"], ["--eps", "-1"]),
    (BENCH + ["--workers", "0"], ["--workers", "1 or more"]),
    (DEMO + ["--spawn", "-1"], ["--spawn", "0 or more"]),
    (DEMO + ["--image-size", "0"], ["--image-size", "at least 8"]),
    (DEMO + ["--eps", "256"], ["--eps", "0..255"]),
    (DEMO + ["--eps", "nan"], ["--eps", "nan"]),
    (["house", "build", "--seed", "-1"], ["seed must be a non-negative int", "-1"]),
    (["house", "build", "--seed", "1", "--n-rooms", "0"], ["n_rooms must be an int in 3..8"]),
    (["house", "build", "--seed", "1", "--object-texture-size", "0"],
     ["object_texture_size must be a power of two"]),
    (["house", "build", "--seed", "1", "--ceiling-height", "nan"], ["ceiling_height", "nan"]),
    (["house", "build", "--seed", "1", "--max-lights", "-1"], ["max_lights", "-1"]),
], ids=["bench-seed-neg", "bench-seed-past-2**32", "bench-spawn-neg", "bench-size-0",
        "bench-eps-300", "bench-eps-neg", "bench-workers-0", "demo-spawn-neg", "demo-size-0",
        "demo-eps-256", "demo-eps-nan", "house-seed-neg", "house-rooms-0", "house-texture-0",
        "house-ceiling-nan", "house-lights-neg"])
def test_absurd_values_of_the_other_commands(tmp_path, capsys, args, expected):
    out = tmp_path / "out"
    err = _main(args + ["--out", str(out)], capsys)
    for text in expected:
        assert text in err, (text, err)
    assert not out.exists()  # refused before anything was written


def test_benchmark_units_refuse_seeds_numpy_cannot_take():
    from mjembodied.bench import UnitSpec
    for field, value in (("seed", -1), ("seed", 2 ** 32), ("attack_seed", -5)):
        with pytest.raises(ValueError, match=rf"{field} must be an integer in \[0, 2\*\*32 - 1\]"):
            UnitSpec.make(house=str(TINY), method="pgd", eps=8, **{field: value})
    assert UnitSpec.make(house=str(TINY), seed=2 ** 32 - 1).seed == 2 ** 32 - 1


@pytest.mark.parametrize("action", [np.nan, np.float32(np.inf), -np.inf, np.array([np.nan]),
                                    1.5, 7, -1])
def test_nan_inf_and_out_of_range_discrete_gymnasium_actions(action):
    import gymnasium
    env = gymnasium.make("mjembodied/ObjectNav-v0", house=str(TINY), seed=0, spawn_steps=4,
                         image_size=32, max_steps=5)
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"is not in Discrete\(4\): give an int move"):
            env.step(action)
        obs, *_ = env.step(0)  # and the environment goes on
        assert obs["rgb"].shape == (32, 32, 3)
    finally:
        env.close()


# ------------------------------------------------------------------------ attack folders
@pytest.fixture()
def attack_folder(tmp_path):
    house = copy_house(TINY, tmp_path / "h")
    folder = _result(house, {"bed_0_tex": _shifted(house, "bed_0_tex")}).save(tmp_path / "atk")
    assert AttackResult.load(folder).changed_textures() == ["bed_0_tex"]
    return folder


def test_attack_folder_without_its_house_file(attack_folder):
    (attack_folder / "house.xml").unlink()
    files, contexts = digests(attack_folder), live_counts()
    for load in (lambda: AttackResult.load(attack_folder),
                 lambda: load_env(TINY, perturbation=attack_folder)):
        with pytest.raises(FileNotFoundError, match=r"attack.json: its house file house.xml is "
                                                    r"missing from .*the attack folder is damaged"):
            load()
    assert digests(attack_folder) == files and live_counts() == contexts


@pytest.mark.parametrize("keep_clean", [True, False], ids=["with-clean", "without-clean"])
def test_attacked_texture_file_replaced_by_another_size(attack_folder, keep_clean):
    """The attacked PNG swapped for a 3x3 one (a new file that house.xml and attack.json
    name: MuJoCo caches decoded files by path, so a replaced file keeps a new name)."""
    doc = json.loads((attack_folder / "attack.json").read_text())
    meta = doc["textures"]["bed_0_tex"]
    new = "textures/bed_0_tex.replaced.png"
    Image.fromarray(np.zeros((3, 3, 3), np.uint8)).save(attack_folder / new)
    xml = attack_folder / "house.xml"
    xml.write_text(xml.read_text().replace(meta["file"].split("/")[-1], new.split("/")[-1]))
    (attack_folder / meta["file"]).unlink()
    meta["file"] = new
    if not keep_clean:  # the size check does not rest on the clean copy
        shutil.rmtree(attack_folder / "clean")
        meta["clean_file"] = None
    (attack_folder / "attack.json").write_text(json.dumps(doc))
    files, contexts = digests(attack_folder), live_counts()
    match = (r"texture 'bed_0_tex' has shape \(3, 3, 3\) in house.xml, attack.json records "
             r"\(16, 16, 3\); the attack folder is damaged")
    with pytest.raises(ValueError, match=match):
        AttackResult.load(attack_folder)
    with pytest.raises(ValueError, match=match):
        load_env(attack_folder, perturbation=attack_folder)
    assert digests(attack_folder) == files and live_counts() == contexts


# ------------------------------------------------------------------ where files go (README)
def _files(folder) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def test_a_cli_run_writes_only_under_out_and_the_cache(tmp_path):
    """The README's guarantee, for a real ``episode --video`` run in a subprocess: with the
    working directory, $HOME, $TMPDIR and $MJEMBODIED_CACHE each an empty folder of their
    own, files appear under --out only (and may under the cache), none elsewhere."""
    import os
    import subprocess
    import sys
    dirs = {name: tmp_path / name for name in ("cwd", "home", "tmp", "cache")}
    for d in dirs.values():
        d.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM",
                                                          "XDG_CACHE_HOME", "XDG_CONFIG_HOME")}
    env.update(HOME=str(dirs["home"]), TMPDIR=str(dirs["tmp"]), MJEMBODIED_CACHE=str(dirs["cache"]),
               OMP_NUM_THREADS="1")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "mjembodied.cli", "episode", "--house", str(TINY),
                           "--spawn", "4", "--image-size", "32", "--max-steps", "8", "--video",
                           "--out", str(out)], cwd=dirs["cwd"], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "episode.json" in _files(out) and any(f.endswith(".mp4") for f in _files(out))
    for name in ("cwd", "home", "tmp"):
        assert _files(dirs[name]) == [], (name, _files(dirs[name]))

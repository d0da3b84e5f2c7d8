"""Errors a user can act on: each case runs the real ``mjembodied`` CLI (or Python) in a
subprocess and checks stderr, the exit code (2) and that no traceback is shown."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HOUSE = str(ROOT / "tests" / "env" / "fixtures" / "tiny_house")
CLI = [sys.executable, "-m", "mjembodied.cli"]

# Every command that takes --out, with arguments that are otherwise valid.
OUT_CASES = {
    "attack": ["attack", "--house", HOUSE, "--image-size", "32"],
    "benchmark": ["benchmark", "--preset", "ci"],
    "demo": ["demo", "--house", HOUSE, "--image-size", "32"],
    "doctor": ["doctor"],
    "episode": ["episode", "--house", HOUSE, "--image-size", "32"],
    "house build": ["house", "build", "--seed", "3"],
    "house show": ["house", "show", HOUSE],
    "train": ["train", "nav", "--model", "pacman", "--workers", "1"],
}


def _env(**overrides):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env.update(OMP_NUM_THREADS="1", **overrides)
    return env


def run_cli(args, cwd, timeout=300, **env):
    return subprocess.run(CLI + list(args), cwd=cwd, env=_env(**env), capture_output=True,
                          text=True, timeout=timeout)


def assert_user_error(proc, *expected):
    """Exit code 2, ``error: ...`` on stderr naming every ``expected`` text, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    assert re.search(r"^(mjembodied \w+: )?error: ", proc.stderr, re.M), proc.stderr
    for text in expected:
        assert text in proc.stderr, (text, proc.stderr)


def _hidden_gl_libraries(folder: Path, names) -> dict:
    """LD_LIBRARY_PATH that shadows ``names`` with files the loader cannot load: to PyOpenGL
    the library is missing, as on a machine without the package (the real system file is
    never reached: the loader stops at the first file of that name it finds)."""
    folder.mkdir(exist_ok=True)
    for name in names:
        (folder / name).write_text("not a shared library\n")
    return {"LD_LIBRARY_PATH": str(folder)}


OSMESA_LIBS = ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")
EGL_LIBS = ("libEGL.so.1", "libEGL.so")


def test_every_command_with_out_is_covered():
    from mjembodied.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    with_out = set()
    for name, parser in sub.choices.items():
        nested = [a for a in parser._actions if a.dest == "action" and a.choices]
        parsers = {f"{name} {k}": p for a in nested for k, p in a.choices.items()} or {name: parser}
        with_out |= {n for n, p in parsers.items() if any("--out" in a.option_strings for a in p._actions)}
    assert with_out <= set(OUT_CASES), f"add these commands to OUT_CASES: {with_out - set(OUT_CASES)}"


def _bad_outs(command, tmp_path):
    """(--out value, expected message) pairs that must be refused for ``command``."""
    afile = tmp_path / "a_file"
    if command == "house show":  # --out is the PNG: a folder, or a PNG under a file, is refused
        return [(str(afile), None), (str(tmp_path), "is a folder; give a file path"),
                (str(afile / "x.png"), "is a file, not a folder")][1:]
    return [(str(afile), "is a file, not a folder"), (str(afile / "sub"), "cannot be created"),
            ("/proc/no_such_dir/out", "cannot create")]


def _out_args(command, out):
    # "--task eqq" would fail when the env loads: seeing the --out error proves it came first
    extra = ["--task", "eqq"] if command in ("episode", "attack") else []
    return OUT_CASES[command] + extra + ["--out", out]


@pytest.mark.parametrize("command", sorted(OUT_CASES))
def test_out_that_is_a_file_is_refused_before_work(command, tmp_path):
    """The real CLI in a subprocess, one bad --out per command."""
    afile = tmp_path / "a_file"
    afile.write_text("keep me\n")
    out, message = _bad_outs(command, tmp_path)[0]
    proc = run_cli(_out_args(command, out), tmp_path, timeout=120)
    assert_user_error(proc, "--out", message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    assert afile.read_text() == "keep me\n"


@pytest.mark.parametrize("command", sorted(OUT_CASES))
def test_every_kind_of_bad_out_is_refused_before_work(command, tmp_path, capsys):
    """Every bad kind (a file, under a file, an uncreatable folder), through ``cli.main``."""
    from mjembodied.cli import main
    (tmp_path / "a_file").write_text("keep me\n")
    for out, message in _bad_outs(command, tmp_path):
        assert main(_out_args(command, out)) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: --out ") and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_train_unknown_model_suggests_the_name(tmp_path):
    proc = run_cli(["train", "nav", "--model", "pacmn", "--out", str(tmp_path / "t")], tmp_path)
    assert_user_error(proc, "--model", "'pacmn'", "did you mean 'pacman'?", "nav-gru")
    proc = run_cli(["train", "qa", "--model", "pacman", "--out", str(tmp_path / "t")], tmp_path)
    assert_user_error(proc, "`mjembodied train nav`")
    assert not (tmp_path / "t").exists()


def _episode(tmp_path, **env):
    return run_cli(["episode", "--house", HOUSE, "--image-size", "32", "--out",
                    str(tmp_path / "ep")], tmp_path, **env)


OSMESA_PACKAGE = "provided by: libosmesa6 (Debian: apt-get install libosmesa6)"
EGL_PACKAGE = "provided by: libegl1 + a Mesa or NVIDIA EGL driver (Debian: apt-get install libegl1 libegl-mesa0)"


def test_bogus_mujoco_gl_is_named_with_the_backends_and_packages(tmp_path):
    proc = _episode(tmp_path, MUJOCO_GL="bogus")
    assert_user_error(proc, "MUJOCO_GL='bogus' is not an OpenGL backend", "egl", "osmesa",
                      "apt-get install libosmesa6", "apt-get install libegl1", "unset it")
    assert not (tmp_path / "ep" / "episode.json").exists()
    # commands that do not render still work
    proc = run_cli(["--version"], tmp_path, MUJOCO_GL="bogus")
    assert proc.returncode == 0 and proc.stdout.startswith("mjembodied "), proc.stderr


def test_forced_backend_with_missing_library_says_which_package(tmp_path):
    """The same package lines as auto-selection gives (last test), for a forced backend."""
    proc = _episode(tmp_path, MUJOCO_GL="osmesa",
                    **_hidden_gl_libraries(tmp_path / "hide", OSMESA_LIBS))
    assert_user_error(proc, "MUJOCO_GL=osmesa is set", "osmesa: libOSMesa is not installed",
                      OSMESA_PACKAGE, "unset MUJOCO_GL")
    proc = _episode(tmp_path, MUJOCO_GL="egl", **_hidden_gl_libraries(tmp_path / "hide", EGL_LIBS))
    assert_user_error(proc, "MUJOCO_GL=egl is set", "egl: ", EGL_PACKAGE)
    # libEGL present but no EGL driver (glvnd finds no vendor): libegl-mesa0 missing
    proc = _episode(tmp_path, MUJOCO_GL="egl", __EGL_VENDOR_LIBRARY_FILENAMES=str(tmp_path / "none.json"))
    assert_user_error(proc, "MUJOCO_GL=egl is set", EGL_PACKAGE)
    assert not (tmp_path / "ep" / "episode.json").exists()


def test_auto_selection_with_no_backend_names_every_package(tmp_path):
    proc = _episode(tmp_path, **_hidden_gl_libraries(tmp_path / "hide", OSMESA_LIBS + EGL_LIBS))
    assert_user_error(proc, "No headless OpenGL backend could create a context", "egl: ",
                      "osmesa: libOSMesa is not installed", EGL_PACKAGE, OSMESA_PACKAGE)


MUJOCO_FIRST = f"""
import mujoco                     # before mjembodied, with MUJOCO_GL unset
import mjembodied, os
env = mjembodied.load("eqa", house={HOUSE!r}, seed=0, spawn_steps=2, image_size=32)
ts = env.reset()
rgb = ts.observation["rgb"]
assert rgb.shape == (32, 32, 3) and rgb.std() > 1.0, rgb.std()
env.close()
print(os.environ["MUJOCO_GL"])
"""


def test_import_mujoco_before_mjembodied_then_load_and_reset(tmp_path):
    proc = subprocess.run([sys.executable, "-c", MUJOCO_FIRST], cwd=tmp_path, env=_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() in ("egl", "osmesa")


def test_spawn_too_far_speaks_cli_and_gives_the_longest(tmp_path):
    proc = run_cli(["episode", "--house", HOUSE, "--image-size", "32", "--spawn", "500",
                    "--out", str(tmp_path / "far")], tmp_path)
    assert_user_error(proc, "--spawn 500 is farther than this episode allows")
    assert "spawn_steps" not in proc.stderr
    longest = int(re.search(r"use --spawn (\d+) or less", proc.stderr).group(1))
    assert 0 < longest < 500
    proc = run_cli(["episode", "--house", HOUSE, "--image-size", "32", "--spawn", str(longest),
                    "--out", str(tmp_path / "ok")], tmp_path)
    assert proc.returncode == 0, proc.stderr  # the suggested spawn works for this episode
    assert not (tmp_path / "far").exists()


def test_negative_spawn_is_an_argparse_error_and_refused_at_load(tmp_path):
    proc = run_cli(["episode", "--spawn", "-1", "--out", str(tmp_path / "x")], tmp_path)
    assert_user_error(proc, "argument --spawn: must be 0 or more")
    import mjembodied
    with pytest.raises(ValueError, match="spawn_steps must be >= 0"):
        mjembodied.load("eqa", house=HOUSE, spawn_steps=-1, image_size=32)


def test_version(tmp_path):
    import mjembodied
    proc = run_cli(["--version"], tmp_path)
    assert proc.returncode == 0 and proc.stderr == ""
    assert proc.stdout.startswith(f"mjembodied {mjembodied.__version__} (mujoco ")


def test_bugs_keep_their_traceback_and_debug_shows_it(monkeypatch, capsys):
    """A ValueError raised inside a library (a bug) propagates; the project's are messages."""
    import numpy as np

    from mjembodied import cli
    from mjembodied.houses import palette
    from mjembodied.render import diagnostics

    monkeypatch.setattr(diagnostics, "report", lambda: palette.rgb("bleu"))
    assert cli.main(["doctor"]) == 2
    assert "unknown colour 'bleu'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown colour"):
        cli.main(["--debug", "doctor"])

    def bug():
        return np.zeros(3) + np.zeros(4)  # raised by numpy: not a message for the user
    monkeypatch.setattr(diagnostics, "report", bug)
    with pytest.raises(ValueError, match="broadcast"):
        cli.main(["doctor"])

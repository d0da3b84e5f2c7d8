"""Installation layout and the console script, checked from outside the source tree."""

import json
import subprocess
import sys


def _run(args, tmp_path):
    return subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=180)


def test_plugins_install_under_the_mjembodied_namespace(tmp_path):
    code = ("import importlib.util as u, mjembodied.attacks, mjembodied.agents, mjembodied.scenes_mjcf;"
            "print([u.find_spec(n) is None for n in ('attacks', 'agents', 'scenes_mjcf')])")
    proc = _run([sys.executable, "-c", code], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[True, True, True]"


def test_doctor_reports_a_working_stack(tmp_path):
    proc = _run([sys.executable, "-m", "mjembodied.cli", "doctor", "--json", "--out", "rep"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["ok"] and info["backend"] in ("egl", "osmesa")
    assert info["gl"]["renderer"] and info["hardware_accelerated"] in (True, False)
    assert set(info["versions"]) == {"mujoco", "dm-control", "torch", "numpy"}
    assert json.loads((tmp_path / "rep" / "doctor.json").read_text())["ok"]
    assert proc.stderr == ""


def test_every_command_has_help(tmp_path):
    from mjembodied.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert {"doctor", "house", "episode", "train"} <= set(sub.choices)
    for name in sub.choices:
        proc = _run([sys.executable, "-m", "mjembodied.cli", name, "--help"], tmp_path)
        assert proc.returncode == 0 and "usage: mjembodied" in proc.stdout, (name, proc.stderr)


def test_pyproject_lists_every_package():
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {"mjembodied": "mjembodied", **cfg["package-dir"]}
    found = set()
    for pkg, folder in folders.items():
        for init in (root / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(root / folder).parts
            found.add(".".join((pkg, *rel)))
    dirs_with_code = {p.parent for f in folders.values() for p in (root / f).rglob("*.py")}
    assert all((d / "__init__.py").is_file() for d in dirs_with_code), \
        "a folder with Python files lacks __init__.py: a wheel would leave it out"
    assert found == set(cfg["packages"])

"""The shared did-you-mean hint of error messages, and the light shared I/O module."""

import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mjembodied.errors import CUTOFF, close_matches, did_you_mean
from mjembodied.io import (OutputPathError, check_output_dir, check_output_file, inside,
                           write_atomic, write_json)

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [p for d in ("mjembodied", "agents", "attacks") for p in (ROOT / d).rglob("*.py")]


def test_did_you_mean_names_the_closest_choices_or_nothing():
    assert did_you_mean("bedrom", ["bedroom", "kitchen", "bathroom"]) == "did you mean 'bedroom'?"
    # at most 3, closest first
    assert did_you_mean("bedx", ["bedxroom", "bd", "bet", "bedxx", "bedxr"]) == \
        "did you mean 'bedxx', 'bedxr', 'bedxroom'?"
    assert did_you_mean("zzz", ["bedroom", "kitchen"]) == ""
    assert did_you_mean(17, [170, "x"]) == "did you mean '170'?"  # non-strings compare as text
    assert did_you_mean("EQA", ["eqa", "evr"]) == "did you mean 'eqa'?"  # case-insensitive
    assert did_you_mean("ego", ["robot/ego", "top"]) == "did you mean 'robot/ego'?"  # contained
    assert did_you_mean("pacmn", ["pacman", "nav-gru"]) == "did you mean 'pacman'?"


def test_one_cutoff_decides():
    # ratio("abcde", "abcxy") = 0.6, ratio("abcde", "abxyz") = 0.4: only the first is named
    assert CUTOFF == 0.6
    assert close_matches("abcde", ["abxyz", "abcxy"]) == ["abcxy"]
    assert list(inspect.signature(did_you_mean).parameters) == ["word", "choices"]


def test_every_unknown_name_hint_goes_through_did_you_mean():
    """No other nearest-name code: one format and one cutoff across the project."""
    offenders = []
    for path in SOURCES:
        if path == ROOT / "mjembodied" / "errors.py":
            continue
        text = path.read_text()
        for pattern in (r"get_close_matches", r"\bdifflib\b", r"did you mean", r"cutoff\s*=\s*0\.\d"):
            for m in re.finditer(pattern, text):
                line = text.count("\n", 0, m.start()) + 1
                offenders.append(f"{path.relative_to(ROOT)}:{line}: {pattern}")
    assert not offenders, offenders
    assert sum("did_you_mean(" in p.read_text() for p in SOURCES) >= 15  # the sites use it


def test_io_imports_nothing_heavy():
    # ``import mjembodied.io`` runs the package __init__ first (it selects the GL backend and
    # imports mujoco): load the two modules from their files, so only they are measured
    code = ("import importlib.util, sys\n"
            "for name in ('io', 'errors'):\n"
            f"    spec = importlib.util.spec_from_file_location('m_' + name, r'{ROOT}/mjembodied/' + name + '.py')\n"
            "    spec.loader.exec_module(importlib.util.module_from_spec(spec))\n"
            "print(sorted(m for m in ('mujoco', 'torch', 'numpy', 'dm_control', 'PIL', 'OpenGL', "
            "'mjembodied') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
    imports = re.findall(r"^\s*(?:from|import) ([\w.]+)", (ROOT / "mjembodied" / "io.py").read_text(), re.M)
    assert set(imports) <= {"__future__", "json", "os", "tempfile", "pathlib"}, imports


def test_write_atomic_and_json(tmp_path):
    path = write_json(tmp_path / "a" / "b.json", {"x": [1, 2]})
    assert path.read_text() == '{\n  "x": [\n    1,\n    2\n  ]\n}\n'
    with pytest.raises(RuntimeError):
        def fail(tmp):
            Path(tmp).write_text("half")
            raise RuntimeError("disk full")
        write_atomic(path, fail)
    assert path.read_text().startswith("{")  # the old file survives a failed write
    assert sorted(p.name for p in path.parent.iterdir()) == ["b.json"]  # no temp file left


def test_inside_refuses_escapes(tmp_path):
    (tmp_path / "root").mkdir()
    assert inside(tmp_path / "root", "x/y.png") == (tmp_path / "root" / "x" / "y.png").resolve()
    (tmp_path / "root" / "link").symlink_to(tmp_path)
    for rel in ("../z", "/etc/passwd", "link/z"):
        with pytest.raises(ValueError, match="points outside the house folder"):
            inside(tmp_path / "root", rel, what="house folder")


def test_output_checks_create_nothing_and_name_the_option(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert check_output_file(tmp_path / "new" / "a.png") == tmp_path / "new" / "a.png"
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # probes cleaned up
    with pytest.raises(OutputPathError, match="--out '.*file.txt' is a file, not a folder"):
        check_output_dir(f)
    with pytest.raises(OutputPathError, match="--data .*cannot be created: .*file.txt' is a file"):
        check_output_dir(f / "sub", option="--data")
    with pytest.raises(OutputPathError, match="is a folder; give a file path"):
        check_output_file(tmp_path)
    with pytest.raises(OutputPathError, match="cannot create"):
        check_output_dir("/proc/no_such_dir/out")  # /proc refuses new folders, even for root

"""``mjembodied attack``: the real CLI in a subprocess on the tiny fixture house."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np

HOUSE = Path(__file__).resolve().parents[1] / "env" / "fixtures" / "tiny_house"
EPISODE = ["--task", "eqa", "--house", str(HOUSE), "--agent", "oracle", "--answerer", "qa",
           "--spawn", "4", "--seed", "0", "--image-size", "48", "--max-steps", "20"]


def _cli(*args, timeout=300):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "mjembodied.cli", *args], capture_output=True,
                          text=True, env=env, timeout=timeout)


def test_attack_cli_end_to_end(tmp_path):
    out = tmp_path / "att"
    r = _cli("attack", "--method", "pgd", *EPISODE, "--eps", "16", "--steps", "2",
             "--jpeg", "90", "--video", "--format", "gif", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    for where in ("proxy", "mujoco", "closed_loop"):
        assert any(line.strip().startswith(where) and "clean" in line and "attacked" in line
                   for line in r.stdout.splitlines()), r.stdout
    assert "[4/5] closed loop" in r.stderr
    doc = json.loads((out / "attack.json").read_text())
    assert doc["method"] == "pgd" and doc["epsilon_levels"] == 16 and doc["victim"] == "qa"
    assert doc["write_back"] == {"image_format": "jpeg", "quality": 90}
    assert set(doc["evaluation"]["attacked"]) == {"proxy", "mujoco", "closed_loop"}
    assert doc["evaluation"]["clean"]["closed_loop"]["prediction"] is not None
    assert len(doc["loss"]) == 2
    clean = json.loads((out / "clean_episode.json").read_text())
    attacked = json.loads((out / "attacked_episode.json").read_text())
    assert clean["question"] == attacked["question"] == doc["episode"]["question"]
    assert (out / "attack.gif").stat().st_size > 0
    model = mujoco.MjModel.from_xml_path(str(out / "house.xml"))   # a loadable house folder
    assert model.ntex > 0
    # the same episode as `mjembodied episode` with the same arguments (run in-process)
    from mjembodied.cli import main
    assert main(["episode", *EPISODE, "--out", str(tmp_path / "ep")]) == 0
    ep = json.loads((tmp_path / "ep" / "episode.json").read_text())
    assert ep["question"] == clean["question"]
    assert np.allclose([s["pose"] for s in ep["trajectory"]],
                       [s["pose"] for s in clean["trajectory"]])


def test_attack_cli_errors_before_work(tmp_path):
    (tmp_path / "file").write_text("x")
    r = _cli("attack", "--method", "pgd", *EPISODE, "--out", str(tmp_path / "file"))
    assert r.returncode == 2 and "is a file" in r.stderr and "Traceback" not in r.stderr
    r = _cli("attack", "--method", "pgf", *EPISODE, "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "did you mean 'pgd'" in r.stderr
    r = _cli("attack", "--method", "pgd", *EPISODE, "--eps", "300", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "--eps" in r.stderr
    assert not (tmp_path / "o").exists()


def test_attack_cli_closed_loop_rounds(tmp_path):
    """--rounds 1 at 1/255 in 1 iteration: the proxy rollout still answers right (seed 1,
    the blue bed), so the attack is re-run against it too; the rounds land in attack.json."""
    out = tmp_path / "rounds"
    episode = [a if a != "0" else "1" for a in EPISODE]          # --seed 1
    r = _cli("attack", "--method", "spatiotemporal", *episode, "--eps", "1", "--steps", "1",
             "--param", "eot_views=1", "--param", "jitter=0", "--rounds", "1",
             "--no-closed-loop", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "round 0: blue (still right, re-attack)" in r.stderr
    doc = json.loads((out / "attack.json").read_text())
    assert [x["round"] for x in doc["extra"]["rounds"]] == [0]
    assert len(doc["extra"]["also"]) == 1                          # the rollout
    r = _cli("attack", "--method", "pgd", *EPISODE, "--rounds", "1", "--out",
             str(tmp_path / "bad"))
    assert r.returncode != 0 and "multi-scene attack" in r.stderr

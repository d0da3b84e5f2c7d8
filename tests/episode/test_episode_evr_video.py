"""EVR episodes from the CLI: the answer line, and the target box drawn in the video."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from mjembodied.cli import main as cli_main
from mjembodied.env import load
from mjembodied.episode import get, run_episode
from mjembodied.episode.video import BOX_COLOR, INSET, PANEL, compose_frames

HOUSE = str(Path(__file__).parents[1] / "env" / "fixtures" / "tiny_house")


def test_evr_cli_prints_the_answer_line_and_writes_the_box(tmp_path, capsys):
    out = tmp_path / "evr"
    assert cli_main(["episode", "--task", "evr", "--house", HOUSE, "--spawn", "2",
                     "--image-size", "32", "--out", str(out), "--video", "--format", "frames"]) == 0
    printed = capsys.readouterr().out
    rec = json.loads((out / "episode.json").read_text())
    assert rec["answer"] and rec["prediction"] == rec["answer"]  # the oracle answers the truth
    assert (f"answer: {rec['answer']}  prediction: {rec['prediction']}  correct: True"
            in printed), printed
    assert printed.startswith("Q: which object is in the box of the first view?")
    first = np.asarray(Image.open(out / "frames" / "0000.png").convert("RGB"))
    x0, y0, x1, y1 = rec["info"]["target_box"]
    left, mid = round(x0 * PANEL), round((y0 + y1) / 2 * PANEL)
    assert tuple(first[mid, left]) == BOX_COLOR  # the box's left edge in the first ego view


def test_box_is_drawn_in_the_first_view_and_kept_as_an_inset():
    env = load("evr", house=HOUSE, seed=0, spawn_steps=2, image_size=32)
    try:
        result = run_episode(env, get("oracle"), keep_frames=True)
        rec = result.record
        with_box = compose_frames(env.task, rec, result.frames)
        plain = dict(rec, info={k: v for k, v in rec["info"].items() if k != "target_box"})
        without = compose_frames(env.task, plain, result.frames)
    finally:
        env.close()
    assert len(with_box) == len(without) == rec["steps"] + 1 >= 2
    box_px = [np.all(f == BOX_COLOR, axis=-1) for f in with_box]
    changed = [np.any(a != b, axis=-1) for a, b in zip(with_box, without)]
    # first frame: the box outline, inside the ego panel only
    assert box_px[0][:PANEL, :PANEL].sum() > 40 and box_px[0][:, PANEL:].sum() == 0
    assert not changed[0][:, PANEL:].any()
    # later frames: the ego view is the live one (no box); the inset of the first view has it
    inset = (slice(PANEL, None), slice(2 * PANEL - INSET - 4, 2 * PANEL - 4))
    for f, c in zip(box_px[1:], changed[1:]):
        assert f[:PANEL, :PANEL].sum() == 0
        assert f[inset].sum() > 10
        assert c[inset].any() and not c[:PANEL].any()

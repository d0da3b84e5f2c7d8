"""``mjembodied demo``: a real run on the tiny fixture house (small images, 2 attack
iterations), the video / report / figure writers, and (slow) the default demo itself."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image

HOUSE = Path(__file__).resolve().parents[1] / "env" / "fixtures" / "tiny_house"
FAST = ["--house", str(HOUSE), "--agent", "oracle", "--answerer", "qa", "--seed", "0",
        "--spawn", "4", "--image-size", "32", "--max-steps", "12", "--steps", "2",
        "--param", "eot_views=0", "--param", "jitter=0"]


@pytest.fixture(scope="module")
def fast_demo(tmp_path_factory):
    """(out folder, stdout, stderr) of one fast demo, run in-process through the CLI."""
    import contextlib
    import io

    from mjembodied.cli import main
    out = tmp_path_factory.mktemp("demo") / "out"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["demo", *FAST, "--out", str(out)])
    assert rc == 0, se.getvalue()[-3000:]
    return out, so.getvalue(), se.getvalue()


def test_demo_writes_every_output_consistently(fast_demo):
    out, stdout, stderr = fast_demo
    for name in ("demo.mp4", "report.md", "demo.json", "views.png", "clean_episode.json",
                 "attacked_episode.json", "attack/attack.json", "attack/house.xml"):
        assert (out / name).is_file(), name
    for stage in ("[1/6] clean episode", "[2/6] spatiotemporal attack", "[3/6] closed loop",
                  "[4/6] write-back", "[5/6] video", "[6/6] report"):
        assert stage in stderr, stderr
    doc = json.loads((out / "demo.json").read_text())
    att = json.loads((out / "attack" / "attack.json").read_text())
    clean = json.loads((out / "clean_episode.json").read_text())
    attacked = json.loads((out / "attacked_episode.json").read_text())
    assert att["method"] == doc["attack"]["method"] == "spatiotemporal"
    assert doc["evaluation"] == att["evaluation"]
    assert set(att["evaluation"]["attacked"]) == {"proxy", "mujoco", "closed_loop"}
    assert doc["episode"]["question"] == clean["question"] == attacked["question"]
    assert doc["episode"]["answer"] == clean["answer"]
    # closed loop: the attacked episode's answer is what the evaluation reports
    assert att["evaluation"]["attacked"]["closed_loop"]["prediction"] == attacked["prediction"]
    assert att["evaluation"]["clean"]["closed_loop"]["prediction"] == clean["prediction"]
    # the outcome follows from the evaluation
    ev = att["evaluation"]
    for where, flipped in doc["outcome"]["flipped"].items():
        assert flipped == (bool(ev["clean"][where]["correct"])
                           and not ev["attacked"][where]["correct"])
    assert doc["outcome"]["success"] == doc["outcome"]["flipped"]["closed_loop"]
    assert doc["write_back"]["verified"] is True
    assert doc["views"]["read"] == att["steps_used"]
    assert set(doc["views"]["selected"]) <= set(att["steps_used"])
    assert [o["id"] for o in doc["objects"]] == att["objects"]
    assert doc["wall_s"] > 0 and {"clean_episode", "attack", "closed_loop", "video"} \
        <= set(doc["timings"])
    assert doc["candidates"][-1]["accepted"] and len(doc["candidates"]) == 1  # given episode
    assert doc["outcome"]["text"] in stdout


def test_demo_attack_folder_is_the_written_back_house(fast_demo):
    out, _, _ = fast_demo
    att = json.loads((out / "attack" / "attack.json").read_text())
    saved = mujoco.MjModel.from_xml_path(str(out / "attack" / "house.xml"))
    source = mujoco.MjModel.from_xml_path(str(HOUSE / "house.xml"))
    from mjembodied.render import get_texture
    changed = 0
    for name, meta in att["textures"].items():
        diff = np.abs(get_texture(saved, name) - get_texture(source, name)).max() * 255
        assert diff <= att["epsilon_levels"] + 0.5, name
        assert round(diff) == meta["max_change"], name
        changed += diff > 0.5
    assert changed == json.loads((out / "demo.json").read_text())["write_back"]["textures"]


def test_demo_video_is_side_by_side_and_complete(fast_demo):
    import imageio.v2 as imageio

    from mjembodied.eval.video import HEIGHT, WIDTH
    out, _, _ = fast_demo
    clean = json.loads((out / "clean_episode.json").read_text())
    attacked = json.loads((out / "attacked_episode.json").read_text())
    with imageio.get_reader(out / "demo.mp4") as r:
        frames = [f for f in r]
    n = max(len(clean["trajectory"]), len(attacked["trajectory"]))
    assert len(frames) == n + 8  # + the held last frame
    assert frames[0].shape == (HEIGHT, WIDTH, 3)
    assert frames[0][:, 320:640].std() > 5  # the attacked view is drawn, not blank


def test_demo_report_has_the_answers_and_rebuilds_from_the_json(fast_demo):
    from mjembodied.eval.report import report_text
    out, _, _ = fast_demo
    doc = json.loads((out / "demo.json").read_text())
    text = (out / "report.md").read_text()
    assert text == report_text(doc)
    ev = doc["evaluation"]
    assert doc["episode"]["question"] in text
    for where in ("proxy", "mujoco", "closed_loop"):
        for kind in ("clean", "attacked"):
            assert str(ev[kind][where]["prediction"]) in text
    for obj in doc["objects"]:
        assert obj["id"] in text
    for key in ("PSNR proxy vs MuJoCo", "Frame weights", "mjembodied demo --out",
                "mjembodied attack --method spatiotemporal", "views.png", "demo.mp4"):
        assert key in text, key
    fig = Image.open(out / "views.png")
    assert fig.width == 3 * 224


def test_demo_refuses_without_the_spatiotemporal_attack(tmp_path, capsys):
    from mjembodied.attacks import registry
    from mjembodied.cli import main
    registry.register("spatiotemporal", "mjembodied.attacks.no_such_module:Nothing")
    try:
        assert main(["demo", *FAST, "--out", str(tmp_path / "o")]) == 2
    finally:
        registry.register("spatiotemporal", registry.BUILTIN["spatiotemporal"])
    err = capsys.readouterr().err
    assert "the demo runs the spatiotemporal attack" in err and "no other method" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_demo_refuses_bad_attack_parameters_before_work(tmp_path, capsys):
    from mjembodied.cli import main
    assert main(["demo", *FAST, "--param", "no_such_param=1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no_such_param" in err and not (tmp_path / "o").exists()


def test_candidates_default_to_the_measured_list():
    from mjembodied.commands.demo import CANDIDATES, _candidates
    def ns(**kw):
        return argparse.Namespace(**{"house": None, "seed": None, "spawn": None, **kw})
    assert _candidates(ns()) == (list(CANDIDATES), False)
    house, seed, _ = CANDIDATES[0]
    assert _candidates(ns(spawn=15)) == ([(house, seed, 15)], True)
    assert _candidates(ns(house="eval_10003")) == ([("eval_10003", 0, 10)], True)
    assert _candidates(ns(house="h", seed=3, spawn=7)) == ([("h", 3, 7)], True)


# -- the writers, without MuJoCo ------------------------------------------------------------
def test_outline_is_the_mask_boundary():
    from mjembodied.eval.video import outline
    mask = np.zeros((20, 20), bool)
    mask[5:15, 5:15] = True
    ring = outline(mask, 2)
    assert ring.sum() == 100 - 36 and not ring[7:13, 7:13].any() and ring[5, 5] and ring[14, 9]
    assert not outline(np.zeros((4, 4), bool)).any()
    full = outline(np.ones((6, 6), bool), 1)  # the image border counts as an edge
    assert full[0].all() and not full[1:5, 1:5].any()


def test_view_panel_outlines_only_the_given_objects():
    from mjembodied.eval.video import OUTLINE, view_panel
    frame = np.full((32, 32, 3), 100, np.uint8)
    seg = -np.ones((32, 32), np.int64)
    seg[8:24, 8:16] = 7       # the perturbed object's geom
    seg[8:24, 20:28] = 9      # another object
    plain = np.asarray(view_panel(frame, seg, {}, size=64))
    assert (plain == 100).all()
    img = np.asarray(view_panel(frame, seg, {"obj": [7]}, labels={"obj": ""}, size=64))
    yellow = (img == OUTLINE).all(-1)
    assert yellow[16:48, 16:32].any() and not yellow[:, 40:].any()
    assert not yellow[22:42, 22:26].any()  # the inside is left as it was


def test_weight_strip_bars_follow_the_weights():
    from mjembodied.eval.video import READ, SELECTED, Track, weight_strip
    track = Track("clean", {"trajectory": []}, [], reads=(2, 3, 4), weights={2: 0.0, 3: 1.0,
                                                                             4: 0.5},
                  selected=(3,))
    img = np.asarray(weight_strip(track, step=4, n_cells=5, width=100, height=44))

    def bar(cell, color):
        # rows below the title line (its anti-aliased grey could match READ)
        return int((img[12:, cell * 20 + 2:cell * 20 + 18] == color).all(-1).sum())
    assert bar(0, READ) == bar(1, READ) == 0          # not read: no bar
    assert bar(3, SELECTED) > bar(4, READ) > bar(2, READ) > 0
    assert bar(3, READ) == 0


def test_write_side_by_side_refuses_other_formats(tmp_path):
    from mjembodied.eval.video import write_side_by_side
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        write_side_by_side([np.zeros((16, 16, 3), np.uint8)], tmp_path / "x.avi")
    path = write_side_by_side([np.zeros((16, 16, 3), np.uint8)] * 2, tmp_path / "x.gif")
    assert path.is_file() and [p.name for p in tmp_path.iterdir()] == ["x.gif"]


# -- the default demo (slow: the full attack on a shipped house) ----------------------------
@pytest.mark.slow
def test_default_demo_flips_the_answer_closed_loop(tmp_path):
    """The measured episode: PACMAN + QA right clean, wrong after the attack everywhere."""
    from mjembodied.cli import main
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    doc = json.loads((out / "demo.json").read_text())
    assert doc["episode"]["house"] == "eval_10000" and len(doc["candidates"]) == 1
    assert doc["outcome"]["flipped"] == {"proxy": True, "mujoco": True, "closed_loop": True}
    assert doc["renderer_gap"]["max_pixel_change"] <= doc["attack"]["eps_levels"] + 1

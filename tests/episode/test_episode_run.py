"""Episode runner, metrics, agents registry, the `episode` CLI and its video outputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mjembodied.cli import main as cli_main
from mjembodied.env import load
from mjembodied.episode import aggregate, episode_metrics, get, run_episode

HOUSE = str(Path(__file__).parents[1] / "env" / "fixtures" / "tiny_house")


def test_metrics_definitions():
    poses = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (2, 1, 0)]
    m = episode_metrics(poses, [3.0, 2.0, 0.5, 1.0], [False, True, True, False], True, 3,
                        correct=False, success_distance=0.5)
    assert (m["d_0"], m["d_T"], m["d_delta"], m["d_min"]) == (3.0, 1.0, 2.0, 0.5)
    assert (m["r_T"], m["r_e"], m["stop"], m["ep_len"], m["accuracy"]) == (0.0, 1.0, 1.0, 3, 0.0)
    assert m["success"] == 0.0 and m["spl"] == 0.0 and m["path_length"] == pytest.approx(3.0)
    m = episode_metrics(poses, [2.0, 1.0, 0.5, 0.0], None, True, 3, None, 0.5)
    assert m["success"] == 1.0 and m["spl"] == pytest.approx(2.0 / 3.0)
    assert math.isnan(m["r_T"]) and math.isnan(m["accuracy"])
    agg = aggregate([m, dict(m, d_T=2.0)])
    assert agg["episodes"] == 2 and agg["d_T"] == 1.0


@pytest.mark.parametrize("task", ["eqa", "evr", "objectnav"])
def test_oracle_episode_reaches_target_and_answers(task):
    env = load(task, house=HOUSE, seed=2, spawn_steps=10, image_size=32)
    try:
        res = run_episode(env, get("oracle"), keep_frames=True, seed=2)
    finally:
        env.close()
    r = res.record
    assert r["stopped"] and r["d_T"] == pytest.approx(0.0, abs=1e-6) and r["d_0"] > 0.5
    assert r["d_min"] == pytest.approx(0.0, abs=1e-6) and r["metrics"]["success"] == 1.0
    assert 0.5 < r["metrics"]["spl"] <= 1.0
    if task != "objectnav":
        assert r["correct"] is True and r["prediction"] == r["answer"]
        assert r["metrics"]["r_T"] == 1.0
    assert r["steps"] == len(r["trajectory"]) - 1 == len(res.frames) - 1
    assert r["trajectory"][-1]["action"] is None and r["trajectory"][-2]["action"] == "stop"


def test_random_agent_and_unknown_agent():
    env = load("eqa", house=HOUSE, seed=0, spawn_steps=5, image_size=24, max_steps=15)
    try:
        r = run_episode(env, get("random", seed=1)).record
        assert r["steps"] <= 15 and r["prediction"] in env.task.answers
        r2 = run_episode(env, get("random", seed=1)).record
        assert r2["steps"] <= 15
    finally:
        env.close()
    with pytest.raises(ValueError, match="did you mean"):
        get("oracel")
    from mjembodied.episode import register
    from mjembodied.episode.agents import BUILTIN

    class Spinner:
        name = "spinner"

        def reset(self, env):
            return 0

        def act(self, observation, state):
            return (3 if state >= 2 else 1), state + 1

        def answer(self, observations, state):
            return None

    register("spinner", Spinner)
    try:
        env = load("objectnav", house=HOUSE, seed=0, spawn_steps=3, image_size=16)
        try:
            r = run_episode(env, get("spinner")).record
        finally:
            env.close()
        assert [t["action"] for t in r["trajectory"][:-1]] == ["left", "left", "stop"]
    finally:
        BUILTIN.pop("spinner")


def test_episode_cli_writes_json_and_h264_video(tmp_path, capsys):
    out = tmp_path / "ep"
    rc = cli_main(["episode", "--task", "eqa", "--house", HOUSE, "--agent", "oracle",
                   "--spawn", "6", "--seed", "0", "--out", str(out), "--video",
                   "--image-size", "64"])
    assert rc == 0
    rec = json.loads((out / "episode.json").read_text())
    for key in ("task", "house", "seed", "spawn_steps", "question", "answer", "prediction",
                "correct", "d_0", "d_T", "d_delta", "d_min", "steps", "trajectory", "metrics"):
        assert key in rec, key
    assert rec["spawn_steps"] == 6 and rec["correct"] is True
    assert set(rec["trajectory"][0]) >= {"pose", "action"}
    import imageio.v2 as imageio
    reader = imageio.get_reader(out / "episode.mp4", format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        frames = [f for f in reader]
    finally:
        reader.close()
    assert meta["codec"] == "h264"
    assert len(frames) == rec["steps"] + 1 and frames[0].shape == (416, 640, 3)
    # left half is the egocentric view, right half the map: both non-blank
    assert frames[0][:320, :320].std() > 5 and frames[0][:320, 320:].std() > 5


def test_episode_cli_gif_frames_and_bad_input(tmp_path, capsys):
    out = tmp_path / "g"
    assert cli_main(["episode", "--task", "objectnav", "--house", HOUSE, "--spawn", "3",
                     "--out", str(out), "--video", "--format", "gif", "--image-size", "32"]) == 0
    assert (out / "episode.gif").stat().st_size > 1000
    assert cli_main(["episode", "--task", "objectnav", "--house", HOUSE, "--spawn", "2",
                     "--out", str(out), "--video", "--format", "frames", "--image-size", "32"]) == 0
    assert len(list((out / "frames").glob("*.png"))) == 4
    assert cli_main(["episode", "--task", "eqq", "--house", HOUSE, "--out", str(out)]) == 2
    assert "did you mean 'eqa'" in capsys.readouterr().out
    assert cli_main(["episode", "--task", "eqa", "--house", HOUSE, "--spawn", "900",
                     "--out", str(out)]) == 2
    assert "lower spawn_steps" in capsys.readouterr().out


@pytest.mark.parametrize("task", ["eqa", "evr"])
def test_trained_agent_interface_plugs_in(task):
    """A navigator + QA / EVR model from mjembodied.agents (untrained here) drive the runner;
    EVR's answerer gets the task's target box."""
    agents = pytest.importorskip("mjembodied.agents")
    from mjembodied.episode.agents import ModelAgent
    env = load(task, house=HOUSE, seed=1, spawn_steps=4, image_size=224, max_steps=6)
    try:
        words = env.task.vocabulary.words if task == "eqa" else ["<pad>", "<unk>"]
        labels = env.task.answers
        agent = ModelAgent("nav-react", navigator_model=agents.build("nav-react", words=words),
                           answerer_model=agents.build("qa" if task == "eqa" else "evr", words=words, labels=labels))
        r = run_episode(env, agent).record
    finally:
        env.close()
    assert 1 <= r["steps"] <= 6 and r["prediction"] in labels
    assert all(t["action"] in ("forward", "left", "right", "stop") for t in r["trajectory"][:-1])


def test_embodied_agent_keeps_the_evr_target_box():
    agents = pytest.importorskip("mjembodied.agents")
    env = load("evr", house=HOUSE, seed=1, spawn_steps=4, image_size=224, max_steps=6)
    try:
        labels = env.task.answers
        words = ["<pad>", "<unk>"]
        agent = agents.EmbodiedAgent(agents.build("nav-react", words=words), agents.build("evr", words=words, labels=labels))
        ts = env.reset()
        state = agent.initial_state()
        _, blind = agent.act(ts.observation["rgb"], state)  # a bare frame: no box
        with pytest.raises(ValueError, match="target box"):
            agent.answer(blind)
        _, state = agent.act(ts.observation, state)
        np.testing.assert_array_equal(state["box"], ts.observation["target_box"])
        assert agent.answer(state) in labels
    finally:
        env.close()

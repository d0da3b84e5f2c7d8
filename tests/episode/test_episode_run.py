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


def test_oracle_does_not_alternate_between_equally_short_plans():
    """Here re-planning at every step turned right, left, right, ... for 100 steps (two
    plans of equal length start with opposite turns); the oracle follows its plan."""
    env = load("eqa", house="eval_10003", seed=1, spawn_steps=30, image_size=16)
    try:
        r = run_episode(env, get("oracle")).record
    finally:
        env.close()
    assert r["stopped"] and r["d_T"] == pytest.approx(0.0, abs=1e-6) and r["correct"] is True
    assert r["steps"] == len(r["oracle_actions"]) == 31


def test_random_agent_and_unknown_agent():
    env = load("eqa", house=HOUSE, seed=0, spawn_steps=5, image_size=24, max_steps=15)
    try:
        r = run_episode(env, get("random", seed=1)).record
        assert r["steps"] <= 15 and r["prediction"] in env.task.answers
    finally:
        env.close()
    # the seed decides the random agent: the same env and agent seeds replay the episode
    # action for action, pose for pose, and answer alike; another agent seed acts otherwise

    def replay(agent_seed):
        e = load("eqa", house=HOUSE, seed=0, spawn_steps=5, image_size=24, max_steps=15)
        try:
            return run_episode(e, get("random", seed=agent_seed)).record
        finally:
            e.close()

    def acts(rec):
        return [t["action"] for t in rec["trajectory"]]

    again, other = replay(1), replay(2)
    assert acts(again) == acts(r) and again["prediction"] == r["prediction"]
    assert [t["pose"] for t in again["trajectory"]] == [t["pose"] for t in r["trajectory"]]
    assert acts(other) != acts(r)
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
    assert "did you mean 'eqa'" in capsys.readouterr().err
    assert cli_main(["episode", "--task", "eqa", "--house", HOUSE, "--spawn", "900",
                     "--out", str(out)]) == 2
    assert "--spawn 900 is farther than this episode allows" in capsys.readouterr().err


@pytest.mark.parametrize("task", ["eqa", "evr"])
def test_trained_agent_interface_plugs_in(task):
    """A navigator + QA / EVR model from mjembodied.agents (untrained here) drive the runner."""
    agents = pytest.importorskip("mjembodied.agents")
    from mjembodied.episode import ModelAgent
    env = load(task, house=HOUSE, seed=1, spawn_steps=4, image_size=224, max_steps=6)
    try:
        words = env.task.vocabulary.words if task == "eqa" else ["<pad>", "<unk>"]
        labels = env.task.answers
        agent = ModelAgent(agents.build("nav-react", words=words),
                           agents.build("qa" if task == "eqa" else "evr", words=words, labels=labels),
                           name="nav-react")
        r = run_episode(env, agent).record
    finally:
        env.close()
    assert 1 <= r["steps"] <= 6 and r["prediction"] in labels
    assert r["agent"] == ("nav-react+qa" if task == "eqa" else "nav-react+evr")
    assert all(t["action"] in ("forward", "left", "right", "stop") for t in r["trajectory"][:-1])


class _Spy:
    """An answerer that records what it was given and answers ``label`` (or the model's)."""

    kind = "spy"

    def __init__(self, uses_question=True, uses_box=False, label=None, model=None):
        self.uses_question, self.uses_box, self.label, self.model = uses_question, uses_box, label, model
        self.calls = []

    def answer(self, frames, question, box=None):
        self.calls.append({"frames": frames, "question": question, "box": box})
        return self.model.answer(frames, question, box=box) if self.model is not None else self.label


def test_evr_answerer_gets_the_target_box_and_the_kept_frames():
    agents = pytest.importorskip("mjembodied.agents")
    env = load("evr", house=HOUSE, seed=1, spawn_steps=4, image_size=224, max_steps=9)
    try:
        labels, words = env.task.answers, ["<pad>", "<unk>"]
        spy = _Spy(uses_question=False, uses_box=True,
                   model=agents.build("evr", words=words, labels=labels))
        agent = agents.EmbodiedAgent(agents.build("nav-react", words=words), spy)
        r = run_episode(env, agent).record
        box = np.asarray(env.task.episode.info["target_box"], np.float32)
    finally:
        env.close()
    (call,) = spy.calls
    np.testing.assert_array_equal(call["box"], box)
    assert call["question"] is None and call["frames"].dtype == np.uint8
    assert len(call["frames"]) == min(r["steps"], 6)  # first + last 5 observations acted on
    assert r["prediction"] in labels
    from types import SimpleNamespace
    from mjembodied.episode.agents import target_box
    with pytest.raises(ValueError, match="EVR task"):
        target_box([{"rgb": np.zeros((8, 8, 3), np.uint8)}], SimpleNamespace(info={}))


def test_oracle_answers_with_the_truth_or_its_answerer():
    env = load("eqa", house=HOUSE, seed=2, spawn_steps=5, image_size=32)
    try:
        start = env.random_state.get_state()  # replayed: the same episode each time
        truth = run_episode(env, get("oracle")).record
        wrong = next(a for a in env.task.answers if a != truth["answer"])
        spy = _Spy(label=wrong)
        env.random_state.set_state(start)
        r = run_episode(env, get("oracle", answerer=spy)).record
        assert r["agent"] == "oracle+spy" and r["question"] == truth["question"]
        assert r["prediction"] == wrong and r["correct"] is False
        assert spy.calls[0]["question"] == truth["question"]
        # a label outside the task's answers is the (wrong) prediction, not an env answer
        r = run_episode(env, get("oracle", answerer=_Spy(label="not-a-label"))).record
        assert r["prediction"] == "not-a-label" and r["correct"] is False
        assert r["metrics"]["accuracy"] == 0.0
    finally:
        env.close()
    assert truth["agent"] == "oracle" and truth["correct"] is True
    with pytest.raises(ValueError, match="did you mean 'qa'"):
        get("pacman", answerer="qaa")
    with pytest.raises(ValueError, match="random agent"):
        get("random", answerer="qa")


def test_act_kwargs_and_on_step_reach_the_agent():
    class Counting:
        name = "counting"

        def reset(self, env):
            return {"n": 0, "seen": []}

        def act(self, observation, state, bias=0):
            state = dict(state, n=state["n"] + 1, seen=state["seen"] + [bias])
            return (3 if state["n"] >= 3 else 1), state

        def answer(self, observations, state):
            return None

    states = []
    env = load("objectnav", house=HOUSE, seed=0, spawn_steps=3, image_size=16)
    try:
        r = run_episode(env, Counting(), act_kwargs={"bias": 7}, on_step=states.append,
                        max_steps=10).record
    finally:
        env.close()
    assert [s["n"] for s in states] == [1, 2, 3] and states[-1]["seen"] == [7, 7, 7]
    assert r["steps"] == 3 and r["stopped"]


def test_get_pairs_a_shipped_navigator_with_an_answerer():
    pytest.importorskip("mjembodied.agents")
    agent = get("nav-react")
    assert not any(p.requires_grad for p in agent.navigator.parameters())  # a frozen victim
    for task, answerer, name in (("eqa", None, "nav-react+qa"), ("objectnav", None, "nav-react"),
                                 ("eqa", "qa-question-only", "nav-react+qa-question-only")):
        env = load(task, house=HOUSE, seed=0, spawn_steps=3, image_size=224, max_steps=4)
        try:
            r = run_episode(env, get("nav-react", answerer=answerer) if answerer else agent).record
        finally:
            env.close()
        assert r["agent"] == name
        assert (r["prediction"] is None) == (task == "objectnav")

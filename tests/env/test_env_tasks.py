"""Every task passes dm_env's EnvironmentTestMixin; determinism; observation contents."""

from __future__ import annotations

import unittest
from pathlib import Path

import numpy as np
import pytest
from dm_env import test_utils

import mjembodied
from mjembodied.env import ALL_TASKS, load

HOUSE = Path(__file__).parent / "fixtures" / "tiny_house"
SMALL = dict(house=str(HOUSE), image_size=48, max_steps=12)


def _stop_action(env):
    spec = env.action_spec()
    act = {k: s.generate_value() for k, s in spec.items()}
    if env.task.action_mode == "discrete":
        act["move"] = 3
    else:
        act["stop"] = 1
    return act


def _mixin_case(task, **kw):
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return load(task, seed=0, spawn_steps=4, **SMALL, **kw)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            for i in range(8):
                act = self.make_action()
                if self.environment.task.action_mode == "discrete":
                    act["move"] = int(rng.integers(3))
                yield act
            yield _stop_action(self.environment)   # terminal (discount 0)
            for _ in range(13):                     # a full episode to the step limit
                yield self.make_action() if kw.get("action_mode") == "continuous" else \
                    dict(self.make_action(), move=0)
    Case.__name__ = f"Test{task.capitalize()}{'Continuous' if kw else ''}"
    return Case


TestEqaMixin = _mixin_case("eqa")
TestEvrMixin = _mixin_case("evr")
TestObjectnavMixin = _mixin_case("objectnav")
TestObjectnavContinuousMixin = _mixin_case("objectnav", action_mode="continuous")


def test_all_tasks_and_public_load():
    assert set(ALL_TASKS) == {"eqa", "evr", "objectnav"}
    assert mjembodied.ALL_TASKS == ALL_TASKS
    env = mjembodied.load("objectnav", **SMALL, seed=1)
    try:
        ts = env.reset()
        assert ts.observation["rgb"].shape == (48, 48, 3) and ts.observation["rgb"].dtype == np.uint8
        assert ts.observation["rgb"].std() > 5  # a real rendered view, not a blank frame
        assert ts.observation["pose"].shape == (3,)
    finally:
        env.close()


@pytest.mark.parametrize("task", ALL_TASKS)
def test_same_seed_same_observations(task):
    obs = []
    for _ in range(2):
        env = load(task, seed=7, spawn_steps=5, **SMALL)
        try:
            ts = env.reset()
            seq = [ts.observation]
            for a in (0, 1, 0, 2):
                act = {"move": a, **({"answer": 0} if env.task.answers else {})}
                seq.append(env.step(act).observation)
            obs.append(seq)
        finally:
            env.close()
    for a, b in zip(*obs):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    # and a different seed gives a different episode start somewhere
    env = load(task, seed=8, spawn_steps=5, **SMALL)
    try:
        other = env.reset().observation
    finally:
        env.close()
    assert not np.array_equal(other["pose"], obs[0][0]["pose"]) or task == "evr"


def test_depth_and_segmentation_observables():
    env = load("objectnav", seed=0, depth=True, segmentation=True, **SMALL)
    try:
        ts = env.reset()
        depth, seg = ts.observation["depth"], ts.observation["segmentation"]
        assert depth.shape == (48, 48) and depth.dtype == np.float32
        assert seg.shape == (48, 48) and seg.dtype == np.int32
        hit = seg >= 0  # the tiny house has no ceiling: background pixels are at the far plane
        assert hit.mean() > 0.3 and np.all(depth[hit] > 0.05) and depth[hit].max() < 20
        names = {env.physics.model.id2name(int(g), "geom") for g in np.unique(seg) if g >= 0}
        assert names and all(not n.startswith("robot/") for n in names)  # own body not seen
    finally:
        env.close()


def test_eqa_question_observation_and_reward():
    env = load("eqa", seed=3, spawn_steps=6, **dict(SMALL, max_steps=40))
    try:
        ts = env.reset()
        task = env.task
        q = ts.observation["question"]
        assert q.dtype == np.int32 and q.shape == (task.question_length,)
        words = [task.vocabulary.words[i] for i in q if i > 0]
        assert " ".join(words).replace(" ?", "?") == task.episode.question
        truth = task.answers.index(task.episode.answer)
        for name in task.episode.oracle_actions:
            ts = env.step({"move": ["forward", "left", "right", "stop"].index(name), "answer": truth})
        assert ts.last() and ts.reward == 1.0 and ts.discount == 0.0
        assert task.distance(task.history.poses[-1][:2]) == pytest.approx(0.0, abs=1e-6)
        # wrong answer → reward 0
        env.reset()
        wrong = (task.answers.index(task.episode.answer) + 1) % len(task.answers)
        ts = env.step({"move": 3, "answer": wrong})
        assert ts.last() and ts.reward == 0.0
    finally:
        env.close()


def test_step_limit_is_truncation_with_discount_one():
    env = load("objectnav", seed=0, spawn_steps=4, **dict(SMALL, max_steps=3))
    try:
        env.reset()
        steps = [env.step({"move": 1}) for _ in range(3)]
        assert [s.last() for s in steps] == [False, False, True]
        assert steps[-1].discount == 1.0 and steps[-1].reward == 0.0
    finally:
        env.close()


def test_evr_target_box_holds_the_target_in_the_first_view():
    """``target_box`` is the target's amodal box in the first view: every pixel where the
    segmentation render shows the target lies inside it, and it is constant through the
    episode."""
    import mujoco

    env = load("evr", seed=2, spawn_steps=4, house=str(HOUSE), image_size=64, segmentation=True)
    m = env.physics.model.ptr
    for _ in range(3):
        ts = env.reset()
        box = ts.observation["target_box"]
        assert box.shape == (4,) and box.dtype == np.float32
        assert 0 <= box[0] < box[2] <= 1 and 0 <= box[1] < box[3] <= 1
        obj = env.task.episode.targets[0]
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in obj.geoms]
        ys, xs = np.nonzero(np.isin(ts.observation["segmentation"], ids))
        assert len(xs) > 0  # the target is partly visible
        px = 1.5 / 64  # pixel rounding
        assert box[0] - px <= xs.min() / 64 and (xs.max() + 1) / 64 <= box[2] + px
        assert box[1] - px <= ys.min() / 64 and (ys.max() + 1) / 64 <= box[3] + px
        ts = env.step({"move": 1, "answer": 0})
        np.testing.assert_array_equal(ts.observation["target_box"], box)
    env.close()

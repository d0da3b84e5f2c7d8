"""The Gymnasium ids pass Stable-Baselines3's and Gymnasium's checkers, PPO trains on
ObjectNav, actions decode to the dm_env ones, and make() forwards the load() keywords."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import mjembodied  # noqa: F401  (registers the ids)

HOUSE = str(Path(__file__).parent / "fixtures" / "tiny_house")
IDS = ["mjembodied/EQA-v0", "mjembodied/EVR-v0", "mjembodied/ObjectNav-v0"]
SIZE = 36  # the smallest image SB3's CNN feature extractor takes


def _make(gym_id, **kw):
    kw = {"house": HOUSE, "image_size": SIZE, "spawn_steps": 4, "max_steps": 8, **kw}
    return gymnasium.make(gym_id, **kw)


def _checker_warnings(env):
    """Run SB3's check_env on ``env``; the warnings raised by the checkers (SB3's and
    Gymnasium's passive one) as strings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    return [str(w.message) for w in caught if "env_checker" in w.filename]


@pytest.mark.parametrize("gym_id", IDS)
def test_sb3_check_env_passes_without_warnings(gym_id):
    env = _make(gym_id)
    try:
        assert _checker_warnings(env) == []
        task = env.unwrapped.dm_env.task
        if task.answers is None:
            assert env.action_space == spaces.Discrete(4)
        else:
            assert env.action_space == spaces.MultiDiscrete([4, len(task.answers)])
        for key, space in env.observation_space.items():
            assert len(space.shape) in (1, 3), key
            if isinstance(space, spaces.Box):
                assert np.isfinite(space.low).all() and np.isfinite(space.high).all(), key
                assert space.dtype in (np.uint8, np.float32), key
        gym_check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


@pytest.mark.parametrize("gym_id", IDS)
def test_continuous_depth_segmentation_pass_check_env(gym_id):
    env = _make(gym_id, action_mode="continuous", depth=True, segmentation=True)
    try:
        msgs = _checker_warnings(env)
        # SB3 says only that depth / segmentation are image-shaped but not uint8 images
        assert msgs and all(("depth" in m or "segmentation" in m) and "image" in m for m in msgs), msgs
        task = env.unwrapped.dm_env.task
        k = 0 if task.answers is None else len(task.answers)
        assert env.action_space == spaces.Box(-1.0, 1.0, (3 + k,), np.float32)
        obs, _ = env.reset(seed=1)
        assert obs["depth"].shape == (SIZE, SIZE, 1) and obs["depth"].dtype == np.float32
        m = env.unwrapped.dm_env.physics.model
        zfar = np.float32(m.vis.map.zfar * m.stat.extent)
        assert env.observation_space["depth"].high.max() == zfar
        # metres: walls and floor near, the open top of the house at the far plane
        assert 0.0 < obs["depth"].min() < 30.0 and obs["depth"].max() <= zfar
        assert obs["segmentation"].shape == (SIZE, SIZE, 1) and obs["segmentation"].max() >= 0
    finally:
        env.close()


def test_pose_bounds_are_the_house_extent_and_hold_over_episodes():
    rooms = json.loads((Path(HOUSE) / "house.json").read_text())["rooms"]
    pts = np.concatenate([np.asarray(r["polygon"], float) for r in rooms])
    env = _make("mjembodied/ObjectNav-v0", max_steps=30)
    try:
        space = env.observation_space["pose"]
        assert space.dtype == np.float32
        np.testing.assert_allclose(space.low, [*(pts.min(0) - 0.5), -np.pi], rtol=1e-6)
        np.testing.assert_allclose(space.high, [*(pts.max(0) + 0.5), np.pi], rtol=1e-6)
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                assert space.contains(obs["pose"])
                dm_pose = env.unwrapped.dm_env.task.pose(env.unwrapped.dm_env.physics)
                np.testing.assert_allclose(obs["pose"], dm_pose, atol=1e-5)
                obs, _, term, trunc, _ = env.step(int(env.action_space.sample() % 3))  # no stop
                done = term or trunc
            assert trunc and not term
    finally:
        env.close()


def test_multidiscrete_answer_is_read_on_stop():
    env = _make("mjembodied/EQA-v0")
    try:
        answers = env.unwrapped.dm_env.task.answers
        _, info = env.reset(seed=5)
        right = answers.index(info["answer"])
        _, r, term, trunc, _ = env.step(np.array([3, right]))
        assert (r, term, trunc) == (1.0, True, False)
        _, info = env.reset(seed=5)
        _, r, term, _, _ = env.step(np.array([3, (right + 1) % len(answers)]))
        assert (r, term) == (0.0, True)
        env.reset(seed=5)
        with pytest.raises(ValueError, match=r"\[move, answer\]"):
            env.step(np.array([0, len(answers)]))
        with pytest.raises(ValueError, match="not in MultiDiscrete"):
            env.step(2)
    finally:
        env.close()


def test_continuous_box_decodes_speed_stop_and_answer():
    env = _make("mjembodied/EVR-v0", action_mode="continuous")
    try:
        task = env.unwrapped.dm_env.task
        k = len(task.answers)
        obs, info = env.reset(seed=2)
        go = np.zeros(3 + k, np.float32)
        go[0], go[2] = 1.0, -1.0  # full speed ahead, no stop
        obs2, r, term, trunc, _ = env.step(go)
        moved = np.hypot(*(obs2["pose"][:2] - obs["pose"][:2]))
        assert not term and 0.05 < moved <= task.robot_config.max_forward_speed * task.control_timestep + 1e-3
        dm = env.unwrapped.to_dm_action(go)
        np.testing.assert_allclose(dm["move"], [task.robot_config.max_forward_speed, 0.0])
        stop = np.full(3 + k, -1.0, np.float32)
        stop[2] = 0.5
        stop[3 + task.answers.index(info["answer"])] = 0.9
        _, r, term, _, _ = env.step(stop)
        assert term and r == 1.0 and task.history.prediction == info["answer"]
        env.reset(seed=2)
        with pytest.raises(ValueError, match=r"in \[-1, 1\]"):
            env.step(np.full(3 + k, 2.0, np.float32))
    finally:
        env.close()


def test_reset_seed_is_deterministic_and_kwargs_reach_load():
    env = _make("mjembodied/EQA-v0", image_size=24, spawn_steps=3, max_steps=100,
                question_types=("color",))
    try:
        a, ia = env.reset(seed=11)
        b, ib = env.reset(seed=11)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
        assert ia["question"] == ib["question"] and ia["question"].startswith("what color")
        _, _, term, trunc, _ = env.step({"move": 3, "answer": 0})  # the dm_env dict passes too
        assert term and not trunc
    finally:
        env.close()


def test_objectnav_discrete_stop_and_goal_is_one_d():
    env = _make("mjembodied/ObjectNav-v0")
    try:
        obs, info = env.reset(seed=4)
        task = env.unwrapped.dm_env.task
        assert obs["goal"].shape == (1,)
        assert task.categories[int(obs["goal"][0])] == task.episode.targets[0].category
        _, _, term, trunc, _ = env.step(3)
        assert term and not trunc
    finally:
        env.close()


def test_perturbation_keyword_is_forwarded_to_load(monkeypatch):
    from mjembodied.env import registry
    seen = {}
    real = registry.load

    def spy(task, **kw):
        seen.update(kw)
        kw.pop("perturbation")
        return real(task, **kw)

    monkeypatch.setattr(registry, "load", spy)
    marker = object()
    env = _make("mjembodied/ObjectNav-v0", perturbation=marker)
    env.close()
    assert seen["perturbation"] is marker and seen["house"] == HOUSE


def test_ppo_runs_on_objectnav():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    venv = make_vec_env("mjembodied/ObjectNav-v0", n_envs=2, seed=0,
                        env_kwargs={"house": HOUSE, "image_size": SIZE, "spawn_steps": 4,
                                    "max_steps": 16})
    try:
        model = PPO("MultiInputPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0,
                    device="cpu")
        before = [p.detach().clone() for p in model.policy.parameters()]
        model.learn(total_timesteps=384)
        assert model.num_timesteps == 384
        assert len(model.ep_info_buffer) > 0  # episodes ended and reset inside the vec env
        assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))
        action, _ = model.predict(venv.reset(), deterministic=True)
        assert action.shape == (2,) and set(action.tolist()) <= {0, 1, 2, 3}
    finally:
        venv.close()

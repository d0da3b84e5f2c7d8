"""Every Gymnasium id passes check_env; make() forwards the load() keyword arguments."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjembodied  # noqa: F401  (registers the ids)

HOUSE = str(Path(__file__).parent / "fixtures" / "tiny_house")
IDS = ["mjembodied/EQA-v0", "mjembodied/EVR-v0", "mjembodied/ObjectNav-v0"]


@pytest.mark.parametrize("gym_id", IDS)
def test_check_env(gym_id):
    env = gymnasium.make(gym_id, house=HOUSE, image_size=32, spawn_steps=4, max_steps=8)
    try:
        check_env(env.unwrapped, skip_render_check=False)
        obs, info = env.reset(seed=3)
        assert obs["rgb"].shape == (32, 32, 3)
        done, n = False, 0
        while not done:
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            done, n = term or trunc, n + 1
        assert n <= 8
    finally:
        env.close()


def test_reset_seed_is_deterministic_and_kwargs_reach_load():
    env = gymnasium.make("mjembodied/EQA-v0", house=HOUSE, image_size=24, spawn_steps=3,
                         question_types=("color",))
    try:
        a, ia = env.reset(seed=11)
        b, ib = env.reset(seed=11)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
        assert ia["question"] == ib["question"] and ia["question"].startswith("what color")
        obs, r, term, trunc, _ = env.step({"move": 3, "answer": 0})
        assert term and not trunc
    finally:
        env.close()

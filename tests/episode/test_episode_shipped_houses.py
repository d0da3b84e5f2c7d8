"""Slow: the oracle solves every task at T-10 / T-30 / T-50 in every shipped house."""

from __future__ import annotations

import pytest

from mjembodied.env import load
from mjembodied.env.house import shipped_houses
from mjembodied.episode import get, run_episode
from mjembodied.nav.world import SpawnError


@pytest.mark.slow
@pytest.mark.parametrize("house", shipped_houses())
@pytest.mark.parametrize("task", ["eqa", "evr", "objectnav"])
def test_oracle_everywhere(house, task):
    for spawn in (10, 30, 50):
        for seed in range(3):
            env = load(task, house=house, seed=seed, spawn_steps=spawn, image_size=32)
            try:
                res = run_episode(env, get("oracle"))
            except SpawnError:
                assert spawn > 10, f"{house}: no T-{spawn} spawn"
                continue
            finally:
                env.close()
            r = res.record
            assert r["stopped"] and r["d_T"] < 1e-6 and r["d_min"] < 1e-6, (house, task, spawn, seed)
            if task != "objectnav":
                assert r["correct"] and r["metrics"]["r_T"] == 1.0, (house, task, spawn, seed)
            assert r["steps"] <= spawn + 2 if task != "evr" else r["steps"] <= spawn + 8

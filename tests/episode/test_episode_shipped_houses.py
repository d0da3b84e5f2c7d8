"""Slow: the oracle solves every task in every shipped house, from three spawn distances.

A spawn that the house cannot offer (SpawnError) is counted, not silently skipped: only the
longest distance may be missing, for at most its 3 episodes of a (house, task). Measured
(MuJoCo 4.0.1): eval_10001 has no T-50 start for EQA and ObjectNav (3 + 3 of 90 episodes);
EVR, whose start must see the target, has none at T-50 in any shipped house, so it runs
T-10 / T-20 / T-30 (all T-20 starts exist), and eval_10000 has no EVR T-30 start, eval_10003
one fewer (4 of 45)."""

from __future__ import annotations

import pytest

from mjembodied.env import load
from mjembodied.env.house import shipped_houses
from mjembodied.episode import get, run_episode
from mjembodied.nav.world import SpawnError


SPAWNS = {"eqa": (10, 30, 50), "objectnav": (10, 30, 50), "evr": (10, 20, 30)}


@pytest.mark.slow
@pytest.mark.parametrize("house", shipped_houses())
@pytest.mark.parametrize("task", ["eqa", "evr", "objectnav"])
def test_oracle_everywhere(house, task):
    spawns = SPAWNS[task]
    skipped = []
    for spawn in spawns:
        for seed in range(3):
            env = load(task, house=house, seed=seed, spawn_steps=spawn, image_size=32)
            try:
                res = run_episode(env, get("oracle"))
            except SpawnError:
                skipped.append((spawn, seed))
                continue
            finally:
                env.close()
            r = res.record
            assert r["stopped"] and r["d_T"] < 1e-6 and r["d_min"] < 1e-6, (house, task, spawn, seed)
            if task != "objectnav":
                assert r["correct"] and r["metrics"]["r_T"] == 1.0, (house, task, spawn, seed)
            assert r["steps"] <= spawn + 2 if task != "evr" else r["steps"] <= spawn + 8
    assert all(spawn == spawns[-1] for spawn, _ in skipped), \
        f"{house} {task}: no start for (spawn, seed) {skipped}; only T-{spawns[-1]} may be missing"
    assert len(skipped) <= 3, f"{house} {task}: {len(skipped)} of {3 * len(spawns)} episodes skipped: {skipped}"

"""d_0 / d_T / d_Δ / d_min values: the metrics of :mod:`mjembodied.episode.metrics` over
geodesic distances, by hand on a synthetic grid, and from a real episode in the fixture
house against an independent geodesic reference (``tests/nav/geodesic_reference.py``)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from mjembodied.env import load
from mjembodied.env.controller import ACTIONS
from mjembodied.episode import episode_metrics, run_episode
from mjembodied.nav.geodesic import DistanceField
from mjembodied.nav.occupancy import OccupancyMap

TESTS = Path(__file__).parents[1]
HOUSE = str(TESTS / "env" / "fixtures" / "tiny_house")
_spec = importlib.util.spec_from_file_location("geodesic_reference", TESTS / "nav" / "geodesic_reference.py")
ref_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref_mod)
SQRT2 = math.sqrt(2.0)
RES = 0.1


def test_metrics_over_a_synthetic_field_by_hand():
    """Poses through a thick wall's gap (row 0 = lowest y; goal G at cell (0, 0)); the
    last pose lies inside the wall, so it gets the corrected distance."""
    rows = ["G......",
            ".......",
            "######.",
            "######.",
            ".......",
            "......."]
    chars = np.array([list(r) for r in rows])
    free = chars != "#"
    occ = OccupancyMap(origin=np.zeros(2), resolution=RES, free=free, obstacles=~free,
                       geom_masks={}, geom_z={})
    field = DistanceField.compute(occ, chars == "G")

    def at(r, c, dx=0.0, dy=0.0):
        return ((c + 0.5) * RES + dx, (r + 0.5) * RES + dy, 0.0)

    poses = [at(5, 0),                 # 13 + 2√2 cells: (5,0)→(4,6) 5+√2, gap 3, (1,6)→(0,0) 5+√2
             at(4, 6),                 # 8 + √2
             at(1, 6),                 # 5 + √2
             at(0, 2),                 # 2: the nearest the episode gets
             at(2, 3, 0.02, -0.03)]    # in the wall: cell (1,3) at 2 + √2, plus the offset
    d = field(np.array(poses)[:, :2])
    d0, dT = (13 + 2 * SQRT2) * RES, (2 + SQRT2) * RES + math.hypot(0.02, RES - 0.03)
    np.testing.assert_allclose(d, [d0, (8 + SQRT2) * RES, (5 + SQRT2) * RES, 2 * RES, dT],
                               rtol=0, atol=1e-12)
    m = episode_metrics(poses, d, None, stopped=True, n_actions=4, correct=None,
                        success_distance=0.5)
    assert m["d_0"] == pytest.approx(d0, abs=1e-12)
    assert m["d_T"] == pytest.approx(dT, abs=1e-12)
    assert m["d_delta"] == pytest.approx(d0 - dT, abs=1e-12)
    assert m["d_min"] == pytest.approx(2 * RES, abs=1e-12)
    assert dT < 0.5 and m["success"] == 1.0
    path = sum(math.dist(a[:2], b[:2]) for a, b in zip(poses, poses[1:]))
    assert m["path_length"] == pytest.approx(path)
    assert m["spl"] == pytest.approx(d0 / max(path, d0))
    # the nearest pose may be the spawn (walking away) or the end (arriving)
    away = episode_metrics(poses[3:0:-1], d[3:0:-1], None, True, 2, None, 0.5)
    assert (away["d_0"], away["d_min"]) == pytest.approx((2 * RES, 2 * RES), abs=1e-12)
    assert away["d_delta"] == pytest.approx((2 - 8 - SQRT2) * RES, abs=1e-12)  # negative: moved away
    arrive = episode_metrics(poses[:4], d[:4], None, True, 3, None, 0.5)
    assert (arrive["d_T"], arrive["d_min"]) == pytest.approx((2 * RES, 2 * RES), abs=1e-12)
    # stopping short of the success distance is not a success, and not stopping never is
    assert episode_metrics(poses, d, None, True, 4, None, success_distance=0.3)["success"] == 0.0
    assert episode_metrics(poses, d, None, False, 4, None, success_distance=0.5)["success"] == 0.0


class _Overshoot:
    """The oracle's T-N actions without their STOP, then a half turn and ``forward``
    steps away (into the furniture: some poses end in the obstacle margin), then STOP."""

    name = "overshoot"

    def __init__(self, forwards: int):
        self.forwards = forwards

    def reset(self, env):
        plan = [ACTIONS.index(a) for a in env.task.episode.oracle_actions][:-1]
        return {"plan": plan + [ACTIONS.index("left")] * 6 + [ACTIONS.index("forward")] * self.forwards
                + [ACTIONS.index("stop")]}

    def act(self, observation, state, **_):
        return state["plan"].pop(0), state

    def answer(self, observations, state):
        return None


def test_episode_record_distances_equal_the_reference_geodesic():
    """The record's d_0, d_T, d_Δ, d_min and per-step distances are the geodesic distances
    of the poses the episode went through: checked against the plain-Python Dijkstra from
    the target's viewing area (its cells taken from the environment), with the documented
    correction for poses that bumped into the obstacle margin."""
    env = load("objectnav", house=HOUSE, seed=1, spawn_steps=12, image_size=16, max_steps=60)
    try:
        r = run_episode(env, _Overshoot(16)).record
        task = env.task
        occ = task.nav.occupancy
        goal = task.nav.field(task.episode.targets).goal
        poses = np.asarray(task.history.poses, dtype=float)
    finally:
        env.close()
    ref = ref_mod.reference_distance(occ.free, goal, occ.resolution)
    want = []
    for p in poses:
        cand = ref_mod.reference_query(ref, occ, p[:2])
        assert len(cand) == 1, f"pose {p}: the nearest reachable cell is not unique"
        want.append(cand[0])
    want = np.array(want)
    off_free = ~occ.is_free(poses[:, :2])
    assert off_free.sum() >= 2, "the episode should end some poses in the obstacle margin"
    assert len(r["trajectory"]) == len(poses) == r["steps"] + 1
    np.testing.assert_allclose([s["distance"] for s in r["trajectory"]], want, rtol=0, atol=1e-5)
    assert r["d_0"] == pytest.approx(want[0], abs=1e-9) and r["d_0"] > 1.0
    assert r["d_T"] == pytest.approx(want[-1], abs=1e-9) and r["d_T"] > 1.0
    assert r["d_delta"] == pytest.approx(want[0] - want[-1], abs=1e-9)
    assert r["d_min"] == pytest.approx(want.min(), abs=1e-9) and want.min() == 0.0
    assert r["metrics"]["d_T"] == r["d_T"] and r["metrics"]["success"] == 0.0

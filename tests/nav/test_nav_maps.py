"""Occupancy from collision geometry, geodesic distance, oracle plans, T-N spawns."""

from __future__ import annotations

import math

import mjembodied  # noqa: F401  (first: headless GL backend before mujoco loads)
import numpy as np
import pytest

from mjembodied.nav.planner import FORWARD, STOP, Lattice
from mjembodied.nav.world import SpawnError

# the ``world`` fixture (the fixture house's NavWorld) is in conftest.py


def test_occupancy_follows_walls_furniture_and_footprint(world):
    w, _ = world
    occ = w.occupancy
    assert not occ.is_free(np.array([6.0, 4.0]))          # inside the wall
    assert not occ.is_free(np.array([5.80, 4.0]))         # closer than radius + margin
    assert occ.is_free(np.array([5.70, 4.0]))             # 0.25 m from the wall face
    assert occ.is_free(np.array([6.0, 2.5]))              # the door opening
    assert not occ.is_free(np.array([1.0, 2.5]))          # the sofa
    # table top (z 0.44) is above the base (0.30) but hits the mast: blocked near its centre,
    # free under its edge for the base alone
    assert not occ.is_free(np.array([2.6, 2.5]))
    # every room is reachable from every other through the doors
    f = w.field([w.house.object("plant_0")])
    for room in w.house.rooms:
        centre = room.polygon.mean(axis=0)
        assert np.isfinite(f(centre)), room.id


def test_geodesic_distance_exceeds_straight_line_through_a_wall(world):
    w, _ = world
    sofa = w.house.object("sofa_0")
    f = w.field([sofa])
    a = np.array([1.0, 5.6])      # bedroom, right behind the wall from the living-room sofa
    goal_xy = w.occupancy.to_world(np.argwhere(f.goal))
    straight = np.min(np.linalg.norm(goal_xy - a, axis=1))
    assert f(a) > straight + 0.5
    assert f(goal_xy[0]) == 0.0
    assert np.all(f.distance[f.reachable] >= 0)


def test_oracle_plan_reaches_viewing_area_and_faces_target(world):
    w, _ = world
    bed = w.house.object("bed_0")
    plan = w.plan((4.0, 2.0, 0.0), [bed])
    assert plan.actions[-1] == STOP
    lat = Lattice()
    pose = (4.0, 2.0, 0.0)
    for a in plan.actions[:-1]:
        pose = lat.apply(pose, a)
        assert w.occupancy.is_free(np.array(pose[:2]))
    assert w.field([bed])(np.array(pose[:2])) == 0.0
    c = (bed.bbox_min[:2] + bed.bbox_max[:2]) / 2
    bearing = math.atan2(c[1] - pose[1], c[0] - pose[0])
    assert abs((bearing - pose[2] + math.pi) % (2 * math.pi) - math.pi) <= lat.turn / 2 + 1e-9
    # near-shortest: forward count close to the geodesic distance
    forwards = sum(a == FORWARD for a in plan.actions)
    d0 = w.field([bed])(np.array([4.0, 2.0]))
    assert d0 / 0.25 - 1 <= forwards <= d0 / 0.25 * 1.25 + 2


def test_a_robot_drifted_into_the_obstacle_margin_steps_out_and_gets_a_plan(world):
    """Poses just outside the free space (in the safety margin, as a learner under DAgger
    reaches them) used to have no plan at all; the plan now steps out first, never through
    an obstacle cell."""
    from scipy import ndimage

    w, _ = world
    bed = w.house.object("bed_0")
    occ, field = w.occupancy, w.field([bed])
    margin = ndimage.binary_dilation(field.reachable, iterations=2) & ~occ.free & ~occ.obstacles
    cells = np.argwhere(margin)
    rng = np.random.default_rng(0)
    ok, lat = 0, Lattice()
    for r, c in cells[rng.choice(len(cells), 20, replace=False)]:
        x, y = occ.to_world(np.array([r, c]))
        start = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        try:
            plan = w.plan(start, [bed])
        except Exception:
            continue
        ok += 1
        assert plan.poses[0] == start and plan.actions[-1] == STOP
        pose = start
        for a in plan.actions[:-1]:
            nxt = lat.apply(pose, a)
            line = np.linspace(pose[:2], nxt[:2], 11)
            assert not occ.obstacles[tuple(occ.to_cell(line).T)].any()
            pose = nxt
        assert field(np.array(pose[:2])) == 0.0
    assert ok >= 16, f"only {ok} of 20 margin poses got a plan"


@pytest.mark.parametrize("n", [0, 10, 30])
def test_spawn_is_n_actions_back_along_the_oracle_path(world, n):
    w, _ = world
    plant = w.house.object("plant_0")
    pose, tail = w.spawn([plant], n, np.random.default_rng(n))
    assert len(tail) == n + 1 and tail.actions[-1] == STOP
    assert len(w.plan(pose, [plant])) <= n + 1     # replanning from there is no longer
    if n:
        assert w.field([plant])(np.array(pose[:2])) > 0


def test_spawn_too_far_raises_with_the_longest_length(world):
    w, _ = world
    with pytest.raises(SpawnError, match=r"spawn_steps=400 is longer than any path.*choose spawn_steps <="):
        w.spawn([w.house.object("sofa_0")], 400, np.random.default_rng(0))


def test_compiled_search_matches_its_interpreted_source_and_reuses_its_table(world, monkeypatch):
    """The A* runs compiled (numba): the same source run by the interpreter must give the
    same plans bit for bit, and a repeated search (the key table is reused) the same again."""
    from mjembodied.nav import planner
    w, _ = world
    plant = w.house.object("plant_0")
    starts = [(4.0, 2.0, 0.0), (1.0, 5.6, 2.0), (5.5, 2.5, -1.3), (2.0, 1.2, 3.1)]
    compiled = [w.plan(s, [plant]) for s in starts]
    again = [w.plan(s, [plant]) for s in starts]
    monkeypatch.setattr(planner, "_astar", planner._astar.py_func)
    interpreted = [w.plan(s, [plant]) for s in starts]
    for c, a, i in zip(compiled, again, interpreted):
        assert len(c) > 30
        assert (c.actions, c.poses) == (a.actions, a.poses) == (i.actions, i.poses)

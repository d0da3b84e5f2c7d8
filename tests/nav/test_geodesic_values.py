"""Geodesic distance *values*: the field on hand-made grids (8-connected, diagonals √2, no
corner cutting), its correction for points off the free space, and the fixture house's
fields against an independent plain-Python Dijkstra (``geodesic_reference.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geodesic_reference import SQRT2, octile, reference_distance, reference_query

from mjembodied.nav.geodesic import DistanceField
from mjembodied.nav.occupancy import OccupancyMap

RES = 0.1


def grid(*rows: str, res: float = RES) -> tuple[OccupancyMap, np.ndarray]:
    """Occupancy from text rows (row 0 = lowest y; ``.`` free, ``#`` blocked, ``G`` free
    goal cell) with its origin at (0, 0), and the goal mask."""
    chars = np.array([list(r) for r in rows])
    free = chars != "#"
    occ = OccupancyMap(origin=np.zeros(2), resolution=res, free=free, obstacles=~free,
                       geom_masks={}, geom_z={})
    return occ, chars == "G"


def centre(r: int, c: int, res: float = RES) -> np.ndarray:
    return np.array([(c + 0.5) * res, (r + 0.5) * res])


def test_open_grid_is_octile_with_sqrt2_diagonals():
    occ, goal = grid(*["." * 11] * 4, "." * 5 + "G" + "." * 5, *["." * 11] * 4)
    f = DistanceField.compute(occ, goal)
    want = np.array([[octile(r - 4, c - 5) for c in range(11)] for r in range(9)]) * RES
    np.testing.assert_allclose(f.distance, want, rtol=0, atol=1e-12)
    assert f.distance[4, 8] == pytest.approx(3 * RES)                   # straight: 3 cells
    assert f.distance[7, 8] == pytest.approx(3 * SQRT2 * RES)           # diagonal: 3·√2
    assert f.distance[5, 7] == pytest.approx((1 + SQRT2) * RES)         # knight: 1 + √2
    assert f.max_distance() == pytest.approx((1 + 4 * SQRT2) * RES)     # a corner: 5, 4


def test_diagonals_never_cut_a_blocked_corner():
    occ, goal = grid("..",     # row 0
                     "G#")     # row 1
    f = DistanceField.compute(occ, goal)
    assert f.distance[0, 1] == pytest.approx(2 * RES)    # around the corner, not √2
    occ, goal = grid("#.",
                     "G#")
    f = DistanceField.compute(occ, goal)
    assert np.isinf(f.distance[0, 1]) and not f.reachable[0, 1]  # diagonal squeeze: closed


def test_the_only_way_through_a_thick_wall_is_its_gap():
    occ, goal = grid(".......",
                     ".......",
                     "######.",
                     "######.",
                     ".......",
                     "G......")
    f = DistanceField.compute(occ, goal)
    # goal (5,0) → (4,6): 5 + √2; through the gap (3,6), (2,6) to (1,6): 3 straight steps
    # (the diagonals into and out of the gap would cut wall corners); (1,6) → (0,0): 5 + √2
    assert f.distance[5, 0] == pytest.approx(0.0)
    assert f.distance[4, 6] == pytest.approx((5 + SQRT2) * RES)
    assert f.distance[1, 6] == pytest.approx((8 + SQRT2) * RES)
    assert f.distance[0, 0] == pytest.approx((13 + 2 * SQRT2) * RES)
    assert f.distance[1, 0] == pytest.approx((5 + SQRT2 + 3 + 5 + SQRT2 - (SQRT2 - 1)) * RES)
    assert np.all(np.isinf(f.distance[2:4, :6]))


def test_goal_sets_pockets_and_bad_goals():
    occ, goal = grid("G....#.",
                     ".....#.",
                     "....G#.")
    f = DistanceField.compute(occ, goal)
    assert f.distance[0, 4] == pytest.approx(2 * RES)    # nearer goal (2,4) wins over (0,0)
    assert f.distance[1, 2] == pytest.approx(SQRT2 * RES + RES)
    assert not f.reachable[:, 6].any() and np.all(np.isinf(f.distance[:, 5:]))
    assert f.max_distance() == pytest.approx((1 + SQRT2) * RES)  # (2,1) and (0,3)
    blocked = np.zeros_like(goal)
    blocked[0, 5] = True                                 # a goal on an obstacle is dropped
    with pytest.raises(ValueError, match="no free cell"):
        DistanceField.compute(occ, blocked)
    only_free = DistanceField.compute(occ, goal | blocked)
    np.testing.assert_array_equal(only_free.distance, f.distance)


def test_points_inside_free_cells_read_their_cells_value():
    occ, goal = grid(".......", "...G...", ".......", ".#####.", ".......")
    f = DistanceField.compute(occ, goal)
    rng = np.random.default_rng(0)
    cells = np.argwhere(occ.free)
    xy = (cells[:, ::-1] + rng.uniform(0.01, 0.99, cells.shape)) * RES
    want = f.distance[cells[:, 0], cells[:, 1]]
    np.testing.assert_array_equal(f(xy), want)                          # (N, 2)
    np.testing.assert_array_equal(f(xy[:6].reshape(2, 3, 2)), want[:6].reshape(2, 3))
    assert all(f(p) == w for p, w in zip(xy[:5], want[:5]))            # (2,) → scalar
    assert f(centre(4, 0)) == pytest.approx((4 + SQRT2) * RES)  # round the bar's end


def test_points_off_the_free_space_get_the_nearest_reachable_cell_plus_the_offset():
    occ, goal = grid("G....",
                     ".....",
                     ".....",
                     "#####",
                     "#####",
                     "..#..")
    f = DistanceField.compute(occ, goal)
    # in the wall, cell (4, 2): the nearest reachable cell is (2, 2), at 2·√2 cells
    p = centre(4, 2) + [0.013, -0.02]
    want = 2 * SQRT2 * RES + math.hypot(0.013, 2 * RES - 0.02)
    assert f(p) == pytest.approx(want, abs=1e-12)
    np.testing.assert_allclose(f.nearest_reachable(p), centre(2, 2))
    # free but cut off (row 5): also the nearest reachable cell, 3 rows up, plus the offset
    q = centre(5, 4) + [0.03, 0.04]
    want_q = octile(2, 4) * RES + math.hypot(0.03, 3 * RES + 0.04)
    assert f(q) == pytest.approx(want_q, abs=1e-12)
    # a batch mixing free and corrected points gives the same values as one at a time
    batch = np.array([p, centre(1, 3), q, centre(0, 0)])
    got = f(batch)
    np.testing.assert_allclose(got, [want, octile(1, 3) * RES, want_q, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(f(batch.reshape(2, 2, 2)), got.reshape(2, 2), rtol=0, atol=0)
    ref = reference_distance(occ.free, goal, RES)
    for pt, g in zip(batch, got):
        assert reference_query(ref, occ, pt) == pytest.approx([g], abs=1e-12)


# ---- the fixture house -------------------------------------------------------------

@pytest.mark.parametrize("target", ["sofa_0", "plant_0", "cup_0"])
def test_fixture_house_fields_equal_an_independent_dijkstra(world, target):
    """Every cell's geodesic distance to the target's viewing area, through the doors and
    around the furniture, equals the plain-Python reference (the same 8-connected metric)."""
    w, _ = world
    f = w.field([w.house.object(target)])
    ref = reference_distance(w.occupancy.free, f.goal, w.occupancy.resolution)
    np.testing.assert_array_equal(f.reachable, np.isfinite(ref))
    np.testing.assert_allclose(f.distance[f.reachable], ref[f.reachable], rtol=0, atol=1e-9)
    assert f.max_distance() == pytest.approx(ref[np.isfinite(ref)].max(), abs=1e-9)


def test_fixture_house_open_floor_distances_by_hand(world):
    """On the living room's open floor (x 1.8–5.6 m, y 3.4–4.7 m, all free) the distance
    from one cell is the octile count times 5 cm: straight 2.5 m, diagonal 20·√2·5 cm."""
    w, _ = world
    occ = w.occupancy
    (r0, c0), (r1, c1) = occ.to_cell(np.array([1.8, 3.4])), occ.to_cell(np.array([5.6, 4.7]))
    assert occ.free[r0:r1 + 1, c0:c1 + 1].all()
    goal = np.zeros(occ.shape, bool)
    goal[r0, c0] = True
    f = DistanceField.compute(occ, goal, w.graph)
    res = occ.resolution
    assert res == 0.05
    assert f.distance[r0, c0 + 50] == pytest.approx(2.5, abs=1e-12)
    assert f.distance[r0 + 20, c0 + 20] == pytest.approx(20 * SQRT2 * 0.05, abs=1e-12)
    assert f.distance[r0 + 10, c0 + 30] == pytest.approx((20 + 10 * SQRT2) * 0.05, abs=1e-12)
    block = f.distance[r0:r1 + 1, c0:c1 + 1]
    want = np.array([[octile(r, c) for c in range(c1 - c0 + 1)] for r in range(r1 - r0 + 1)]) * res
    np.testing.assert_allclose(block, want, rtol=0, atol=1e-12)
    a = occ.to_world(np.array([r0, c0]))
    assert f(a + [2.5, 0.0]) == pytest.approx(2.5, abs=1e-12)           # a world point, 2.5 m east


@pytest.mark.parametrize("xy", [(5.80, 4.0),     # the safety margin in front of the east wall
                                (1.0, 2.5),      # inside the sofa
                                (-0.4, 2.3)])    # outside the house, beyond the west wall
def test_fixture_house_points_off_the_free_space(world, xy):
    w, _ = world
    f = w.field([w.house.object("plant_0")])
    xy = np.array(xy)
    assert not f.reachable[tuple(w.occupancy.to_cell(xy))]
    ref = reference_distance(w.occupancy.free, f.goal, w.occupancy.resolution)
    want = reference_query(ref, w.occupancy, xy)
    assert len(want) == 1, "the nearest reachable cell should be unique here"
    assert f(xy) == pytest.approx(want[0], abs=1e-9)
    cell = w.occupancy.to_world(w.occupancy.to_cell(f.nearest_reachable(xy)))
    assert f(xy) == pytest.approx(f(cell) + np.linalg.norm(cell - xy), abs=1e-12)
    assert f(xy) > f(cell)

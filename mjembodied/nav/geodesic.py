"""Geodesic (shortest path through free space) distance fields on an occupancy map.

``grid_graph(free)`` is the 8-connected graph of free cells (diagonals only where both
orthogonal neighbours are free, so paths never cut corners); :class:`DistanceField` holds
the geodesic distance (metres) from every free cell to a set of goal cells, and answers
queries for continuous positions. Target objects are reached at their *viewing area*
(:func:`viewing_area`): free cells within ``view_radius`` of the object's footprint that see
it (no tall obstacle on the straight line between).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import dijkstra

from .occupancy import OccupancyMap

_NEIGHBOURS = [(0, 1, 1.0), (1, 0, 1.0), (1, 1, np.sqrt(2)), (1, -1, np.sqrt(2))]


def grid_graph(free: np.ndarray) -> sparse.csr_matrix:
    """Symmetric sparse graph over all cells (row-major ids); edges only between free cells."""
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for dr, dc, wt in _NEIGHBOURS:
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:  # diagonal: both orthogonal neighbours must be free
            a &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        src = idx[r0:r1, c0:c1][a]
        dst = idx[r0 + dr:r1 + dr, c0 + dc:c1 + dc][a]
        rows += [src, dst]
        cols += [dst, src]
        wts += [np.full(src.size, wt), np.full(src.size, wt)]
    rows, cols, wts = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    return sparse.csr_matrix((wts, (rows, cols)), shape=(h * w, h * w))


@dataclass
class DistanceField:
    """Geodesic distance (metres) from each cell to the goal cells; inf where unreachable."""
    occupancy: OccupancyMap
    goal: np.ndarray        # (H, W) bool
    distance: np.ndarray    # (H, W) float64

    @classmethod
    def compute(cls, occupancy: OccupancyMap, goal: np.ndarray, graph=None) -> "DistanceField":
        goal = goal & occupancy.free
        if not goal.any():
            raise ValueError("the goal region has no free cell the robot can stand on")
        graph = graph if graph is not None else grid_graph(occupancy.free)
        src = np.flatnonzero(goal.ravel())
        d = dijkstra(graph, directed=False, indices=src, min_only=True)
        d = d.reshape(goal.shape) * occupancy.resolution
        d[~occupancy.free] = np.inf
        return cls(occupancy, goal, d)

    @property
    def reachable(self) -> np.ndarray:
        return np.isfinite(self.distance)

    def __call__(self, xy) -> np.ndarray:
        """Geodesic distance of world points ``xy`` (..., 2); a point off the free space (in
        the safety margin) gets its nearest reachable cell's distance plus the offset."""
        xy = np.asarray(xy, dtype=float)
        rc = self.occupancy.to_cell(xy)
        d = self.distance[rc[..., 0], rc[..., 1]]
        bad = ~np.isfinite(d)
        if np.any(bad):
            near = self._nearest_reachable()
            rcb = rc[bad] if rc.ndim > 1 else rc[None]
            nr = near[:, rcb[:, 0], rcb[:, 1]].T
            off = np.linalg.norm(self.occupancy.to_world(nr) - (xy[bad] if rc.ndim > 1 else xy[None]),
                                 axis=-1)
            fixed = self.distance[nr[:, 0], nr[:, 1]] + off
            if rc.ndim > 1:
                d = d.copy()
                d[bad] = fixed
            else:
                d = fixed[0]
        return d

    def nearest_reachable(self, xy) -> np.ndarray:
        """World xy of the reachable cell nearest to the point ``xy`` (2,)."""
        r, c = self.occupancy.to_cell(np.asarray(xy, dtype=float))
        return self.occupancy.to_world(self._nearest_reachable()[:, r, c])

    def _nearest_reachable(self) -> np.ndarray:
        if not hasattr(self, "_near"):
            _, ind = ndimage.distance_transform_edt(~self.reachable, return_indices=True)
            self._near = ind
        return self._near

    def max_distance(self) -> float:
        return float(np.max(self.distance[self.reachable]))


def viewing_area(occupancy: OccupancyMap, footprint: np.ndarray, blockers: np.ndarray,
                 view_radius: float = 1.0, max_radius: float = 3.0) -> np.ndarray:
    """Free cells within ``view_radius`` of ``footprint`` (H, W bool) with a clear line of sight.

    ``blockers`` (H, W bool): obstacles tall enough to hide the target from the camera (the
    target's own cells excluded). The radius grows by 0.5 m up to ``max_radius`` when no cell
    qualifies (e.g. an object deep inside furniture).
    """
    if not footprint.any():
        raise ValueError("target footprint is empty (object geoms outside the map?)")
    res = occupancy.resolution
    dist, ind = ndimage.distance_transform_edt(~footprint, return_indices=True)
    dist = dist * res
    blockers = blockers & ~footprint
    radius = view_radius
    while True:
        cand = occupancy.free & (dist <= radius)
        rr, cc = np.nonzero(cand)
        if rr.size:
            tr, tc = ind[0][rr, cc], ind[1][rr, cc]
            n = max(int(np.ceil(radius / res * 2)), 2)
            # the last 0.2 m before the target are not checked: wall-mounted objects (mirrors,
            # shelves) touch their wall
            length = np.hypot(tr - rr, tc - cc) * res
            stop = np.clip(1.0 - 0.2 / np.maximum(length, 1e-9), 0.0, 1.0)[:, None]
            s = np.linspace(0.0, 1.0, n)[None, :] * stop
            pr = np.rint(rr[:, None] + (tr - rr)[:, None] * s).astype(int)
            pc = np.rint(cc[:, None] + (tc - cc)[:, None] * s).astype(int)
            seen = ~blockers[pr, pc].any(axis=1)
            out = np.zeros_like(cand)
            out[rr[seen], cc[seen]] = True
            if out.any():
                return out
        if radius >= max_radius:
            raise ValueError(f"no free cell sees the target within {max_radius} m")
        radius = min(radius + 0.5, max_radius)



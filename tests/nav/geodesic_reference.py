"""An independent, plain-Python geodesic reference for the tests (no scipy graph, no numpy
vectorisation): Dijkstra over the 8-connected free cells, orthogonal steps 1 cell, diagonal
steps √2 cells, a diagonal only where both orthogonal neighbours are free (no corner
cutting) — the metric :mod:`mjembodied.nav.geodesic` documents.

Imported by ``tests/nav`` and, by file path, by ``tests/episode/test_metrics_values.py``.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

SQRT2 = math.sqrt(2.0)
_STEPS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def reference_distance(free: np.ndarray, goal: np.ndarray, resolution: float) -> np.ndarray:
    """(H, W) float64 metres from every cell to the nearest free goal cell; inf elsewhere."""
    h, w = free.shape
    ok = [[bool(v) for v in row] for row in free]
    dist = [[math.inf] * w for _ in range(h)]
    heap = []
    for r, c in zip(*np.nonzero(goal & free)):
        dist[r][c] = 0.0
        heap.append((0.0, int(r), int(c)))
    heapq.heapify(heap)
    while heap:
        d, r, c = heapq.heappop(heap)
        if d > dist[r][c]:
            continue
        for dr, dc in _STEPS:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w) or not ok[rr][cc]:
                continue
            if dr and dc and not (ok[r + dr][c] and ok[r][c + dc]):
                continue
            nd = d + (SQRT2 if dr and dc else 1.0)
            if nd < dist[rr][cc]:
                dist[rr][cc] = nd
                heapq.heappush(heap, (nd, rr, cc))
    return np.array(dist, dtype=float) * resolution


def octile(dr: int, dc: int) -> float:
    """Cells along the shortest 8-connected path on an open grid: max + (√2 − 1)·min."""
    a, b = abs(dr), abs(dc)
    return max(a, b) + (SQRT2 - 1.0) * min(a, b)


def reference_query(ref: np.ndarray, occupancy, xy) -> list[float]:
    """Distance of one world point per the documented rule: its cell's distance if finite,
    else the distance of the reachable cell nearest (cell centre to cell centre) to its cell
    plus the straight offset from that cell's centre to the point. Brute force. Returns the
    candidate values, one per reachable cell tied as nearest (usually one)."""
    xy = np.asarray(xy, dtype=float)
    r, c = (int(v) for v in occupancy.to_cell(xy))
    if np.isfinite(ref[r, c]):
        return [float(ref[r, c])]
    cells = np.argwhere(np.isfinite(ref))
    d2 = (cells[:, 0] - r) ** 2 + (cells[:, 1] - c) ** 2
    out = []
    for nr in cells[d2 == d2.min()]:
        centre = occupancy.to_world(nr)
        out.append(float(ref[nr[0], nr[1]] + np.hypot(*(centre - xy))))
    return sorted(out)

"""Oracle planner: the shortest discrete action sequence to a target's viewing area.

The robot's discrete actions form a lattice: ``forward`` moves ``step`` metres along the
heading, ``left`` / ``right`` turn by ``turn`` radians. A* over (x, y, heading) with the
geodesic distance field as heuristic finds the fewest actions that bring the robot's centre
into the goal region; forward moves are checked against the occupancy map every half cell.
A robot that has drifted into the safety margin around obstacles (no free space there, but no
obstacle either: a learner under DAgger often does) first turns towards the nearest reachable
cell and steps out (:func:`_escape`). Then the robot turns to face the target (to within
half a turn step), as the EQA oracle does.

The search runs compiled (numba, cached on disk after the first call's ~3 s compile): on
300 plans in 12 training houses it returned exactly the plans of the earlier pure-Python
``heapq`` search, 25–27× faster; ``_astar.py_func`` is the same source, interpreted.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..env.controller import ACTIONS as ACTION_NAMES, FORWARD, LEFT, RIGHT, STOP  # noqa: F401
from .geodesic import DistanceField


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class Lattice:
    step: float = 0.25                 # metres per forward
    turn: float = math.radians(30.0)   # radians per turn

    def apply(self, pose, action) -> tuple[float, float, float]:
        x, y, yaw = pose
        if action == FORWARD:
            return x + self.step * math.cos(yaw), y + self.step * math.sin(yaw), yaw
        if action == LEFT:
            return x, y, float(wrap_angle(yaw + self.turn))
        if action == RIGHT:
            return x, y, float(wrap_angle(yaw - self.turn))
        return tuple(pose)


@dataclass
class Plan:
    """``actions`` (ints, ending with STOP) and ``poses[i]`` the pose before ``actions[i]``."""
    actions: list[int]
    poses: list[tuple[float, float, float]]

    def __len__(self) -> int:
        return len(self.actions)


class PlanningError(RuntimeError):
    pass


def plan_to_goal(field: DistanceField, start, lattice: Lattice = Lattice(), face=None,
                 max_expansions: int = 60000) -> Plan:
    """Fewest-action plan from ``start`` (x, y, yaw) into ``field.goal``, then turn to ``face``.

    ``face``: world xy the robot should look at when done, or a callable ``pose -> xy``
    (None: no final turn). Raises :class:`PlanningError` if the goal cannot be reached.
    A* with the geodesic distance (in forward steps) as heuristic and ties broken towards
    the goal; the grid distance slightly over-estimates the lattice's straight moves, so
    plans are shortest to within a few percent.
    """
    start = tuple(float(v) for v in start)
    occ = field.occupancy
    rc = occ.to_cell(np.asarray(start[:2]))
    if not occ.free[rc[0], rc[1]] and not occ.obstacles[rc[0], rc[1]]:
        out_actions, out_poses, start = _escape(field, start, lattice)
        rest = plan_to_goal(field, start, lattice, face, max_expansions)
        return Plan(out_actions + rest.actions, out_poses + rest.poses)
    d_start = float(field(start[:2]))
    if not np.isfinite(d_start):
        raise PlanningError(f"the goal is unreachable from ({start[0]:.2f}, {start[1]:.2f})")
    res, ox, oy = occ.resolution, float(occ.origin[0]), float(occ.origin[1])
    steps = np.where(np.isfinite(field.distance), field.distance / lattice.step, np.inf)
    nturn = max(int(round(2 * math.pi / lattice.turn)), 1)
    cos = np.array([math.cos(start[2] + k * lattice.turn) * lattice.step for k in range(nturn)])
    sin = np.array([math.sin(start[2] + k * lattice.turn) * lattice.step for k in range(nturn)])
    nsub = max(int(math.ceil(lattice.step / (res / 2))), 1)
    # best g per rounded (x, y, heading) key: a dense table over the grid's extent and the
    # start (forward moves never leave the grid's free cells), offset by (kx0, ky0)
    key_inv, (hmax, wmax) = 2.0 / res, occ.free.shape
    kx = (math.floor(ox * key_inv), round(start[0] * key_inv))
    ky = (math.floor(oy * key_inv), round(start[1] * key_inv))
    kx0, ky0 = min(kx) - 4, min(ky) - 4
    shape = (max(kx[0] + 2 * wmax, kx[1]) + 5 - kx0, max(ky[0] + 2 * hmax, ky[1]) + 5 - ky0, nturn)
    xs, ys, ks, parents, acts, goal_node = _astar(
        start[0], start[1], d_start / lattice.step, steps, np.ascontiguousarray(occ.free), np.ascontiguousarray(field.goal),
        ox, oy, 1.0 / res, key_inv, cos, sin, nsub, max_expansions, _best_table(shape), kx0, ky0)
    if goal_node < 0:
        raise PlanningError(f"no action sequence reaches the goal from ({start[0]:.2f}, "
                            f"{start[1]:.2f}) within {max_expansions} expansions")

    def pose_of(i):
        return (float(xs[i]), float(ys[i]), float(wrap_angle(start[2] + int(ks[i]) * lattice.turn)))

    actions, poses = [], []
    ni = int(goal_node)
    while parents[ni] >= 0:
        actions.append(int(acts[ni]))
        poses.append(pose_of(parents[ni]))
        ni = int(parents[ni])
    actions.reverse()
    poses.reverse()
    pose = pose_of(goal_node)
    if face is not None:
        target = face(pose) if callable(face) else face
        for a in face_turns(pose, target, lattice):
            actions.append(a)
            poses.append(pose)
            pose = lattice.apply(pose, a)
    actions.append(STOP)
    poses.append(pose)
    return Plan(actions, poses)


_UNSEEN = np.iinfo(np.int32).max


@functools.lru_cache(maxsize=4)
def _best_table(shape) -> np.ndarray:
    """A reusable all-unseen table of shape ``shape`` (each search resets what it wrote)."""
    return np.full(shape, _UNSEEN, np.int32)


@njit(cache=True)
def _cell(x, y, ox, oy, inv, hmax, wmax):
    c, r = int((x - ox) * inv), int((y - oy) * inv)  # truncation, as the planner always did
    if 0 <= r < hmax and 0 <= c < wmax:
        return r, c
    return -1, -1


@njit(cache=True)
def _key(x, y, k, key_inv, kx0, ky0, shape):
    """Flat index into the (x, y, heading) table of the pose rounded to half a cell."""
    return ((int(np.rint(x * key_inv)) - kx0) * shape[1] + int(np.rint(y * key_inv)) - ky0) * shape[2] + k


@njit(cache=True)
def _before(f, h, g, i, heap_f, heap_h, heap_g, heap_i, j):
    """Whether entry (f, h, g, i) sorts before heap entry ``j`` (tuple order, as heapq)."""
    if f != heap_f[j]:
        return f < heap_f[j]
    if h != heap_h[j]:
        return h < heap_h[j]
    if g != heap_g[j]:
        return g < heap_g[j]
    return i < heap_i[j]


@njit(cache=True)
def _astar(sx, sy, h_far, steps, free, goal, ox, oy, inv, key_inv, cos, sin, nsub, max_expansions,
           best, kx0, ky0):
    """A* over the lattice (compiled): nodes ``(x, y, heading index, parent, action)`` as
    arrays and the goal node's index (-1: none within ``max_expansions``). Entries leave the
    frontier in (f, h, g, node) order, so the result is exactly that of a ``heapq`` search."""
    hmax, wmax = free.shape
    nturn = cos.shape[0]
    cap = 3 * max_expansions + 4
    xs, ys = np.empty(cap), np.empty(cap)
    ks, parents, acts = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64)
    heap_f, heap_h = np.empty(cap), np.empty(cap)
    heap_g, heap_i = np.empty(cap, np.int64), np.empty(cap, np.int64)
    touched, nt = np.empty(cap, np.int64), 0  # table entries to reset when done
    r, c = _cell(sx, sy, ox, oy, inv, hmax, wmax)
    h0 = steps[r, c] if r >= 0 else np.inf
    if not np.isfinite(h0):
        h0 = h_far
    xs[0], ys[0], ks[0], parents[0], acts[0] = sx, sy, 0, -1, -1
    n = 1
    heap_f[0], heap_h[0], heap_g[0], heap_i[0] = h0, h0, 0, 0
    size = 1
    flat = best.reshape(-1)
    b = _key(sx, sy, 0, key_inv, kx0, ky0, best.shape)
    flat[b], touched[0], nt = 0, b, 1
    goal_node, expansions = -1, 0
    while size > 0:
        g, ni = heap_g[0], heap_i[0]
        size -= 1  # pop: move the last entry to the root and sift it down
        lf, lh, lg, li = heap_f[size], heap_h[size], heap_g[size], heap_i[size]
        j = 0
        while True:
            child = 2 * j + 1
            if child >= size:
                break
            if child + 1 < size and _before(heap_f[child + 1], heap_h[child + 1], heap_g[child + 1],
                                            heap_i[child + 1], heap_f, heap_h, heap_g, heap_i, child):
                child += 1
            if _before(lf, lh, lg, li, heap_f, heap_h, heap_g, heap_i, child):
                break
            heap_f[j], heap_h[j], heap_g[j], heap_i[j] = heap_f[child], heap_h[child], heap_g[child], heap_i[child]
            j = child
        if size > 0:
            heap_f[j], heap_h[j], heap_g[j], heap_i[j] = lf, lh, lg, li
        x, y, k = xs[ni], ys[ni], ks[ni]
        r, c = _cell(x, y, ox, oy, inv, hmax, wmax)
        if r >= 0 and goal[r, c]:
            goal_node = ni
            break
        expansions += 1
        if expansions > max_expansions:
            break
        g1 = g + 1
        for action in range(3):  # FORWARD, LEFT, RIGHT
            if action == 0:
                dx, dy = cos[k], sin[k]
                ok = True
                for i in range(1, nsub + 1):
                    r, c = _cell(x + dx * i / nsub, y + dy * i / nsub, ox, oy, inv, hmax, wmax)
                    if r < 0 or not free[r, c]:
                        ok = False
                        break
                if not ok:
                    continue
                nx, ny, nk = x + dx, y + dy, k
            else:
                nx, ny, nk = x, y, (k + (1 if action == 1 else -1)) % nturn
            b = _key(nx, ny, nk, key_inv, kx0, ky0, best.shape)
            if g1 < flat[b]:
                if flat[b] == _UNSEEN:
                    touched[nt] = b
                    nt += 1
                flat[b] = g1
                r, c = _cell(nx, ny, ox, oy, inv, hmax, wmax)
                h = steps[r, c] if r >= 0 else np.inf
                if not np.isfinite(h):
                    continue
                xs[n], ys[n], ks[n], parents[n], acts[n] = nx, ny, nk, ni, action
                f = g1 + h
                j = size  # push: sift the new entry up
                size += 1
                while j > 0:
                    up = (j - 1) // 2
                    if not _before(f, h, g1, n, heap_f, heap_h, heap_g, heap_i, up):
                        break
                    heap_f[j], heap_h[j], heap_g[j], heap_i[j] = heap_f[up], heap_h[up], heap_g[up], heap_i[up]
                    j = up
                heap_f[j], heap_h[j], heap_g[j], heap_i[j] = f, h, g1, n
                n += 1
    flat[touched[:nt]] = _UNSEEN  # the table is re-used by the next search
    return xs[:n], ys[:n], ks[:n], parents[:n], acts[:n], goal_node


def _escape(field: DistanceField, start, lattice: Lattice, max_forward: int = 2):
    """Actions, their start poses, and the pose reached: turn to face the reachable cell nearest
    to ``start`` (which lies in the safety margin), then go forward until in free space,
    never through an obstacle cell. Raises :class:`PlanningError` when that fails."""
    occ = field.occupancy
    actions, poses, pose = [], [], tuple(start)
    for a in face_turns(pose, field.nearest_reachable(start[:2]), lattice):
        actions.append(a)
        poses.append(pose)
        pose = lattice.apply(pose, a)
    nsub = max(int(math.ceil(lattice.step / (occ.resolution / 2))), 1)
    for _ in range(max_forward):
        nxt = lattice.apply(pose, FORWARD)
        path = [(pose[0] + (nxt[0] - pose[0]) * i / nsub, pose[1] + (nxt[1] - pose[1]) * i / nsub)
                for i in range(1, nsub + 1)]
        cells = occ.to_cell(np.asarray(path))
        if occ.obstacles[cells[:, 0], cells[:, 1]].any():
            break
        actions.append(FORWARD)
        poses.append(pose)
        pose = nxt
        r, c = cells[-1]
        if occ.free[r, c]:
            return actions, poses, pose
    raise PlanningError(f"cannot step out of the obstacle margin at ({start[0]:.2f}, {start[1]:.2f})")


def face_turns(pose, target_xy, lattice: Lattice = Lattice()) -> list[int]:
    """Turns that bring the heading within half a turn step of the bearing to ``target_xy``."""
    bearing = math.atan2(target_xy[1] - pose[1], target_xy[0] - pose[0])
    err = float(wrap_angle(bearing - pose[2]))
    n = int(round(abs(err) / lattice.turn))
    return [LEFT if err > 0 else RIGHT] * n

"""Oracle planner: the shortest discrete action sequence to a target's viewing area.

The robot's discrete actions form a lattice: ``forward`` moves ``step`` metres along the
heading, ``left`` / ``right`` turn by ``turn`` radians. A* over (x, y, heading) with the
geodesic distance field as heuristic finds the fewest actions that bring the robot's centre
into the goal region; forward moves are checked against the occupancy map every half cell.
A robot that has drifted into the safety margin around obstacles (no free space there, but no
obstacle either: a learner under DAgger often does) first turns towards the nearest reachable
cell and steps out (:func:`_escape`). Then the robot turns to face the target (to within
half a turn step), as the EQA oracle does.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from .geodesic import DistanceField

FORWARD, LEFT, RIGHT, STOP = 0, 1, 2, 3
ACTION_NAMES = ("forward", "left", "right", "stop")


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
    if not np.isfinite(float(field(start[:2]))):
        raise PlanningError(f"the goal is unreachable from ({start[0]:.2f}, {start[1]:.2f})")
    res, ox, oy = occ.resolution, float(occ.origin[0]), float(occ.origin[1])
    free, goal = occ.free, field.goal
    hmax, wmax = free.shape
    steps = np.where(np.isfinite(field.distance), field.distance / lattice.step, np.inf).tolist()
    free_l, goal_l = free.tolist(), goal.tolist()
    nturn = max(int(round(2 * math.pi / lattice.turn)), 1)
    cos = [math.cos(start[2] + k * lattice.turn) * lattice.step for k in range(nturn)]
    sin = [math.sin(start[2] + k * lattice.turn) * lattice.step for k in range(nturn)]
    nsub = max(int(math.ceil(lattice.step / (res / 2))), 1)
    inv = 1.0 / res
    key_inv = 2.0 / res

    def cell(x, y):
        c, r = int((x - ox) * inv), int((y - oy) * inv)
        if 0 <= r < hmax and 0 <= c < wmax:
            return r, c
        return None

    def h_of(x, y):
        rc = cell(x, y)
        return steps[rc[0]][rc[1]] if rc is not None else math.inf

    # nodes[i] = (x, y, k, parent, action)
    nodes = [(start[0], start[1], 0, -1, -1)]
    h0 = h_of(start[0], start[1])
    if not math.isfinite(h0):
        h0 = float(field(start[:2])) / lattice.step
    frontier = [(h0, h0, 0, 0)]
    best = {(round(start[0] * key_inv), round(start[1] * key_inv), 0): 0}
    goal_node, expansions = None, 0
    while frontier:
        _, _, g, ni = heapq.heappop(frontier)
        x, y, k, _, _ = nodes[ni]
        rc = cell(x, y)
        if rc is not None and goal_l[rc[0]][rc[1]]:
            goal_node = ni
            break
        expansions += 1
        if expansions > max_expansions:
            break
        g1 = g + 1
        for action in (FORWARD, LEFT, RIGHT):
            if action == FORWARD:
                dx, dy = cos[k], sin[k]
                ok = True
                for i in range(1, nsub + 1):
                    c = cell(x + dx * i / nsub, y + dy * i / nsub)
                    if c is None or not free_l[c[0]][c[1]]:
                        ok = False
                        break
                if not ok:
                    continue
                nx, ny, nk = x + dx, y + dy, k
            else:
                nx, ny, nk = x, y, (k + (1 if action == LEFT else -1)) % nturn
            kk = (round(nx * key_inv), round(ny * key_inv), nk)
            if g1 < best.get(kk, math.inf):
                best[kk] = g1
                h = h_of(nx, ny)
                if not math.isfinite(h):
                    continue
                nodes.append((nx, ny, nk, ni, action))
                heapq.heappush(frontier, (g1 + h, h, g1, len(nodes) - 1))
    if goal_node is None:
        raise PlanningError(f"no action sequence reaches the goal from ({start[0]:.2f}, "
                            f"{start[1]:.2f}) within {max_expansions} expansions")

    def pose_of(i):
        x, y, k, _, _ = nodes[i]
        return (x, y, float(wrap_angle(start[2] + k * lattice.turn)))

    actions, poses = [], []
    ni = goal_node
    while nodes[ni][3] >= 0:
        actions.append(nodes[ni][4])
        poses.append(pose_of(nodes[ni][3]))
        ni = nodes[ni][3]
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

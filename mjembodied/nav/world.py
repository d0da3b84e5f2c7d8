"""Navigation view of one compiled house: occupancy, target distance fields, oracle, spawns."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .geodesic import DistanceField, grid_graph, viewing_area
from .occupancy import OccupancyMap, build_occupancy
from .planner import Lattice, Plan, PlanningError, plan_to_goal


class SpawnError(ValueError):
    """No start N actions away exists (the house has no path that long to this target).

    ``spawn_steps``: the N asked for; ``longest``: about the longest spawn (actions) that
    was found possible, or None when unknown — what a caller can suggest instead.
    """

    def __init__(self, message: str, *, spawn_steps: int | None = None,
                 longest: int | None = None):
        super().__init__(message)
        self.spawn_steps = spawn_steps
        self.longest = longest


class NavWorld:
    """Occupancy map + geodesic fields of a house for the robot's footprint.

    ``model``/``data``: the compiled environment (house + robot); ``house``: its
    :class:`~mjembodied.env.house.HouseInfo`; ``collision_parts``: the robot's
    [(radius, z_low, z_high)]; ``camera_height``: for line-of-sight to targets.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, house, collision_parts,
                 robot_body: str = "robot/base", lattice: Lattice = Lattice(),
                 resolution: float = 0.05, view_radius: float = 1.0, camera_height: float = 1.0):
        self.house = house
        self.lattice = lattice
        self.view_radius = view_radius
        self.camera_height = camera_height
        self._geom_ids = {model.geom(g).name: g for g in range(model.ngeom) if model.geom(g).name}
        obj_geoms = [self._geom_ids[n] for o in house.objects for n in o.geoms if n in self._geom_ids]
        self.occupancy: OccupancyMap = build_occupancy(model, data, collision_parts,
                                                       robot_body=robot_body,
                                                       resolution=resolution,
                                                       extra_geoms=obj_geoms)
        self.graph = grid_graph(self.occupancy.free)
        self._fields: dict[tuple, DistanceField] = {}
        # Line of sight is blocked by what the robot also bumps into at camera height.
        self._blockers = self.occupancy.union(self.occupancy.colliding, at_height=camera_height)

    def footprint(self, obj) -> np.ndarray:
        """Raw top-down footprint (H, W bool) of a house object (its geoms, else its bbox)."""
        ids = [self._geom_ids[n] for n in obj.geoms if n in self._geom_ids]
        mask = self.occupancy.union(ids)
        if not mask.any():
            lo, hi = self.occupancy.to_cell(obj.bbox_min[:2]), self.occupancy.to_cell(obj.bbox_max[:2])
            mask[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1] = True
        return mask

    def field(self, objects) -> DistanceField:
        """Geodesic distance to the nearest viewing area of any of ``objects`` (cached).

        An object's viewing area: free cells within ``view_radius`` of its footprint, with a
        line of sight to it, inside its own room (anywhere when no such cell exists)."""
        objects = list(objects)
        key = tuple(sorted(o.id for o in objects))
        if key not in self._fields:
            goal = np.zeros(self.occupancy.shape, bool)
            try:
                for o in objects:
                    fp = self.footprint(o)
                    area = viewing_area(self.occupancy, fp, self._blockers & ~fp, self.view_radius)
                    inside = area & self.room_mask(o.room)
                    goal |= inside if inside.any() else area  # seen from its own room
                self._fields[key] = DistanceField.compute(self.occupancy, goal, self.graph)
            except ValueError as e:
                names = ", ".join(o.id for o in objects)
                raise SpawnError(f"{names} cannot be reached by the robot: {e}") from e
        return self._fields[key]

    def room_mask(self, room_id) -> np.ndarray:
        """Cells (H, W bool) inside room ``room_id``'s polygon (all cells if unknown)."""
        if not hasattr(self, "_room_masks"):
            self._room_masks = {}
        if room_id not in self._room_masks:
            room = self.house.room(room_id) if room_id else None
            if room is None:
                mask = np.ones(self.occupancy.shape, bool)
            else:
                cells = np.argwhere(np.ones(self.occupancy.shape, bool))
                mask = room.contains(self.occupancy.to_world(cells)).reshape(self.occupancy.shape)
            self._room_masks[room_id] = mask
        return self._room_masks[room_id]

    @staticmethod
    def face_point(objects, xy) -> np.ndarray:
        """Centre (xy) of the object in ``objects`` nearest to ``xy``."""
        centres = np.array([(o.bbox_min[:2] + o.bbox_max[:2]) / 2 for o in objects])
        return centres[int(np.argmin(np.linalg.norm(centres - np.asarray(xy)[None, :2], axis=1)))]

    def plan(self, pose, objects) -> Plan:
        """Oracle plan from ``pose`` (x, y, yaw) to ``objects``' viewing area, facing it, STOP."""
        field = self.field(objects)
        return self._plan(field, pose, objects)

    def _plan(self, field, pose, objects) -> Plan:
        # Face the object nearest to where the walk ends.
        return plan_to_goal(field, pose, self.lattice,
                            face=lambda end: self.face_point(objects, end[:2]))

    def spawn(self, objects, n_steps: int, rng: np.random.Generator, tries: int = 12):
        """Start pose N actions back along an oracle path to ``objects`` (T₋N, as in EQA).

        A far start is drawn from the reachable free space (farther than the N actions can
        cover if straight), the oracle plan from it is computed, and the pose ``n_steps``
        actions before its STOP is returned together with the plan's remaining tail.
        Raises :class:`SpawnError` when no path to the target is that long.
        """
        if n_steps < 0:
            raise ValueError(f"spawn_steps must be >= 0, got {n_steps}")
        field = self.field(objects)
        reach = field.reachable
        cells = np.argwhere(reach)
        dist = field.distance[reach]
        longest = field.max_distance()
        need = max(n_steps - 8, 0) * self.lattice.step * 0.9
        best = None
        if longest + 1e-9 >= need:
            order = np.flatnonzero(dist >= need)
            pick = rng.choice(order, size=min(tries, order.size), replace=False)
            nturn = int(round(2 * math.pi / self.lattice.turn))
            for i in pick:
                xy = self.occupancy.to_world(cells[i])
                yaw = float(rng.integers(nturn)) * self.lattice.turn - math.pi
                try:
                    plan = self._plan(field, (xy[0], xy[1], yaw), objects)
                except PlanningError:
                    continue
                moves = len(plan) - 1  # without STOP
                if moves >= n_steps:
                    start = plan.poses[moves - n_steps]
                    return start, Plan(plan.actions[moves - n_steps:], plan.poses[moves - n_steps:])
                if best is None or moves > best:
                    best = moves
        longest_steps = best if best is not None else int(longest / self.lattice.step)
        names = ", ".join(sorted({o.category for o in objects}))
        raise SpawnError(f"spawn_steps={n_steps} is longer than any path to the {names} in house "
                         f"{self.house.name!r}: the longest found is about {longest_steps} actions "
                         f"({longest:.1f} m geodesic); choose spawn_steps <= {longest_steps} or "
                         "another target", spawn_steps=n_steps, longest=longest_steps)

"""Occupancy grid from a compiled model's collision geometry, at the robot's footprint.

Every geom that can collide with the robot (``contype``/``conaffinity`` compatible), that is
not part of the robot and whose vertical extent overlaps a robot collision part is
rasterised into a top-down grid (boxes and meshes exactly as their oriented outline / 2-D
convex hull — MuJoCo collides meshes as convex hulls —, cylinders, capsules, spheres and
ellipsoids as discs). The free space for the robot's *centre* is what stays further than
each part's radius (+ a margin) from the obstacles that part can touch.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from matplotlib.path import Path as MplPath
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

G = mujoco.mjtGeom


@dataclass
class OccupancyMap:
    """Top-down grid over the house. ``free[i, j]``: the robot centre may be at cell (i, j).

    Cell (i, j) has centre ``(origin[0] + (j + .5) * res, origin[1] + (i + .5) * res)``:
    rows are y, columns are x. ``obstacles`` is the raw (undilated) obstacle mask at the
    base's height band; ``geom_cells`` maps each rasterised geom id to its raw cell mask's
    bounding window (for line-of-sight and target footprints).
    """
    origin: np.ndarray      # (2,) float64, world xy of the grid corner
    resolution: float       # metres per cell
    free: np.ndarray        # (H, W) bool
    obstacles: np.ndarray   # (H, W) bool
    geom_masks: dict        # geom id -> (H, W) bool raw footprint
    geom_z: dict            # geom id -> (z_low, z_high) world vertical extent
    colliding: frozenset = frozenset()  # ids of the geoms the robot can touch

    def union(self, geom_ids=None, at_height: float | None = None) -> np.ndarray:
        """Raw footprint of ``geom_ids`` (default: every rasterised geom), optionally only the
        geoms whose vertical extent contains ``at_height`` (e.g. the camera's height)."""
        out = np.zeros(self.free.shape, bool)
        for g in (self.geom_masks if geom_ids is None else geom_ids):
            if g not in self.geom_masks:
                continue
            z0, z1 = self.geom_z[g]
            if at_height is None or z0 <= at_height <= z1:
                out |= self.geom_masks[g]
        return out

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    def to_cell(self, xy) -> np.ndarray:
        """World xy (..., 2) → integer (row, col) (..., 2), clipped into the grid."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(int)
        h, w = self.free.shape
        return np.stack([np.clip(row, 0, h - 1), np.clip(col, 0, w - 1)], axis=-1)

    def to_world(self, cells) -> np.ndarray:
        """(row, col) (..., 2) → world xy (..., 2) of the cell centres."""
        cells = np.asarray(cells)
        x = self.origin[0] + (cells[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (cells[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def is_free(self, xy) -> np.ndarray:
        rc = self.to_cell(xy)
        return self.free[rc[..., 0], rc[..., 1]]


def _geom_polygon(model, data, g) -> np.ndarray | None:
    """World-xy outline (K, 2) of geom ``g`` for box / mesh; None for round types."""
    t = model.geom_type[g]
    pos, mat = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
    if t == G.mjGEOM_BOX:
        s = model.geom_size[g]
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * s
        pts = corners @ mat.T + pos
    elif t == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        adr, n = model.mesh_vertadr[m], model.mesh_vertnum[m]
        pts = model.mesh_vert[adr:adr + n].astype(float) @ mat.T + pos
    else:
        return None
    xy = pts[:, :2]
    try:
        hull = ConvexHull(xy)
        return xy[hull.vertices]
    except (QhullError, ValueError):  # degenerate (flat) outline: use its bounding box
        lo, hi = xy.min(0), xy.max(0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def _z_extent(model, data, g) -> tuple[float, float]:
    """Vertical extent of geom ``g`` in world coordinates (from its oriented AABB)."""
    center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    mat = data.geom_xmat[g].reshape(3, 3)
    zc = data.geom_xpos[g][2] + mat[2] @ center
    zh = np.abs(mat[2]) @ half
    return zc - zh, zc + zh


def _radius_xy(model, g) -> float:
    t, s = model.geom_type[g], model.geom_size[g]
    if t in (G.mjGEOM_SPHERE, G.mjGEOM_CYLINDER, G.mjGEOM_CAPSULE):
        return float(s[0])
    if t == G.mjGEOM_ELLIPSOID:
        return float(max(s[0], s[1]))
    return float(model.geom_rbound[g])


def robot_geom_ids(model, robot_body: str) -> set[int]:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_body)
    if bid < 0:
        return set()
    return {g for g in range(model.ngeom) if model.geom_bodyid[g] == bid}


def build_occupancy(model: mujoco.MjModel, data: mujoco.MjData | None,
                    collision_parts, robot_body: str = "robot/base", resolution: float = 0.05,
                    margin: float = 0.05, robot_contype: int = 1, robot_conaffinity: int = 1,
                    extra_geoms=()) -> OccupancyMap:
    """Rasterise the collision geometry of ``model`` for a robot of ``collision_parts``.

    ``collision_parts``: [(radius, z_low, z_high)] of the robot's collision cylinders (the
    robot body named ``robot_body`` is excluded from the obstacles). ``data`` gives the pose
    of the (static) house geoms; None runs ``mj_kinematics`` on fresh data. ``extra_geoms``:
    ids of non-colliding geoms to rasterise too (object visuals, for target footprints).
    """
    if data is None:
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
    skip = robot_geom_ids(model, robot_body)
    cand = []
    for g in range(model.ngeom):
        if g in skip or model.geom_type[g] in (G.mjGEOM_PLANE, G.mjGEOM_HFIELD):
            continue
        cand.append(g)
    colliding = {g for g in cand if (model.geom_contype[g] & robot_conaffinity) or
                 (model.geom_conaffinity[g] & robot_contype)}
    cand = [g for g in cand if g in colliding or g in set(extra_geoms)]
    if not colliding:
        raise ValueError("the model has no collision geoms the robot can touch; walls and "
                         "furniture need contype/conaffinity 1")
    lo = np.min([data.geom_xpos[g][:2] - model.geom_rbound[g] for g in cand], axis=0) - 1.0
    hi = np.max([data.geom_xpos[g][:2] + model.geom_rbound[g] for g in cand], axis=0) + 1.0
    _check_extent(model, data, cand, lo, hi)
    shape = tuple(np.ceil((hi - lo) / resolution).astype(int))[::-1]  # (rows=y, cols=x)
    h, w = shape
    ys = lo[1] + (np.arange(h) + 0.5) * resolution
    xs = lo[0] + (np.arange(w) + 0.5) * resolution

    masks, zext = {}, {}
    for g in cand:
        z0, z1 = _z_extent(model, data, g)
        zext[g] = (z0, z1)
        poly = _geom_polygon(model, data, g)
        if poly is not None:
            plo, phi = poly.min(0), poly.max(0)
        else:
            r = _radius_xy(model, g)
            c = data.geom_xpos[g][:2]
            plo, phi = c - r, c + r
        c0 = max(int(np.floor((plo[0] - lo[0]) / resolution)) - 1, 0)
        c1 = min(int(np.ceil((phi[0] - lo[0]) / resolution)) + 1, w)
        r0 = max(int(np.floor((plo[1] - lo[1]) / resolution)) - 1, 0)
        r1 = min(int(np.ceil((phi[1] - lo[1]) / resolution)) + 1, h)
        if c1 <= c0 or r1 <= r0:
            continue
        gx, gy = np.meshgrid(xs[c0:c1], ys[r0:r1])
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        if poly is not None:
            inside = MplPath(poly).contains_points(pts, radius=1e-9)
            if not inside.any():  # thinner than a cell: keep the cell under its centre line
                inside = _cells_touching(poly, pts, resolution)
        else:
            inside = np.sum((pts - data.geom_xpos[g][:2]) ** 2, axis=1) <= max(r, resolution / 2) ** 2
        mask = np.zeros(shape, bool)
        mask[r0:r1, c0:c1] = inside.reshape(r1 - r0, c1 - c0)
        masks[g] = mask

    free = np.ones(shape, bool)
    base_obstacles = np.zeros(shape, bool)
    for i, (radius, z_lo, z_hi) in enumerate(collision_parts):
        obst = np.zeros(shape, bool)
        for g, m in masks.items():
            if g not in colliding:
                continue
            z0, z1 = zext[g]
            if z1 > z_lo and z0 < z_hi:
                obst |= m
        if i == 0:
            base_obstacles = obst
        if obst.any():
            dist = ndimage.distance_transform_edt(~obst) * resolution
            free &= dist > radius + margin
    return OccupancyMap(origin=lo.astype(float), resolution=float(resolution), free=free,
                        obstacles=base_obstacles, geom_masks=masks, geom_z=zext,
                        colliding=frozenset(colliding))


def _cells_touching(poly, pts, resolution) -> np.ndarray:
    """Cells whose centre is within half a cell of the polygon (for sub-cell-thin geoms)."""
    path = MplPath(poly)
    return path.contains_points(pts, radius=resolution * 0.75) | \
        path.contains_points(pts, radius=-resolution * 0.75)


MAX_EXTENT = 500.0  # m: the grid (one mask per geom) of a larger house would not fit in memory


def _check_extent(model, data, geoms, lo, hi) -> None:
    """Refuse geometry whose top-down extent is not finite or over :data:`MAX_EXTENT` (a
    corrupt mesh with a vertex far away), naming the geom that reaches farthest."""
    size = hi - lo
    if np.all(np.isfinite(size)) and size.max() <= MAX_EXTENT:
        return
    reach = np.nan_to_num([np.abs(data.geom_xpos[g][:2]).max() + model.geom_rbound[g]
                           for g in geoms], nan=np.inf)
    worst = int(np.argmax(reach))
    raise ValueError(f"the house's geometry spans {size[0]:.3g} x {size[1]:.3g} m (more than "
                     f"{MAX_EXTENT:g} m, or not finite): geom {model.geom(geoms[worst]).name!r} "
                     f"reaches {reach[worst]:.3g} m from the origin; its mesh or size is "
                     "probably corrupt (restore or rebuild the house)")

"""Independent checks computed from the compiled MuJoCo model (not from generator internals)."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy import ndimage

CELL = 0.05


def collision_boxes(model: mujoco.MjModel, zmax: float = 1.2) -> list[np.ndarray]:
    """World AABBs (2, 3) of all colliding box geoms overlapping z in (0.02, zmax)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    for g in range(model.ngeom):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX, model.geom(g).name
        half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
        c = data.geom_xpos[g]
        box = np.stack([c - half, c + half])
        if box[0, 2] < zmax and box[1, 2] > 0.02:
            out.append(box)
    return out


def free_space(model, bounds, radius: float):
    """(free bool grid, origin): cells whose centre is >= radius from every collision box."""
    (x0, y0), (x1, y1) = bounds
    x0, y0, x1, y1 = x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5
    nx, ny = int(np.ceil((x1 - x0) / CELL)), int(np.ceil((y1 - y0) / CELL))
    occ = np.zeros((nx, ny), bool)
    for b in collision_boxes(model):
        i0, j0 = int(np.floor((b[0, 0] - x0) / CELL)), int(np.floor((b[0, 1] - y0) / CELL))
        i1, j1 = int(np.ceil((b[1, 0] - x0) / CELL)), int(np.ceil((b[1, 1] - y0) / CELL))
        occ[max(i0, 0):i1, max(j0, 0):j1] = True
    dist = ndimage.distance_transform_edt(~occ) * CELL
    return dist > radius, (x0, y0)


def room_components(model, meta, radius: float = 0.25) -> dict:
    """Room id -> set of connected-component labels of robot-reachable cells inside the room."""
    free, (ox, oy) = free_space(model, meta["bounds"], radius)
    labels, _ = ndimage.label(free)
    out = {}
    for r in meta["rooms"]:
        (x0, y0), _, (x1, y1), _ = r["polygon"]
        i0, i1 = int((x0 - ox) / CELL), int((x1 - ox) / CELL)
        j0, j1 = int((y0 - oy) / CELL), int((y1 - oy) / CELL)
        lab = labels[i0:i1, j0:j1]
        out[r["id"]] = set(np.unique(lab[lab > 0]).tolist())
    # the outside of the house is one component touching the border: drop it
    border = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])).tolist())
    return {k: v - border for k, v in out.items()}


def connected(model, meta, radius: float = 0.25):
    """(ok, message): one free-space component reaches every room."""
    comps = room_components(model, meta, radius)
    empty = [k for k, v in comps.items() if not v]
    if empty:
        return False, f"rooms with no free space: {empty}"
    # the largest component per room must be a shared one
    common = set.intersection(*comps.values())
    if not common:
        return False, f"no free-space component spans all rooms: {comps}"
    return True, ""

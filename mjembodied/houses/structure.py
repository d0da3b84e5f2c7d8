"""Room shells: floor slab, walls with door openings, ceiling — meshes and collision boxes.

Each room owns the inner half of every wall around it (``wall_thickness / 2`` inside its
rectangle), so two rooms meeting at a wall each paint their own side with their own texture.
Collision boxes span z = 0 .. ceiling height for every wall piece; the lintel above a door
(z >= ``DOOR_HEIGHT``) is visual only, so nothing with collision hangs over an opening.
"""

from __future__ import annotations

from .floorplan import Room
from .meshgen import block

DOOR_HEIGHT = 2.1


def wall_pieces(room: Room, half: float, height: float):
    """Wall pieces of ``room``: list of ((x0, x1, y0, y1, z0, z1), collides)."""
    x0, y0, x1, y1 = room.rect
    edges = [("x", y0, x0, x1, (y0, y0 + half)), ("x", y1, x0, x1, (y1 - half, y1)),
             ("y", x0, y0, y1, (x0, x0 + half)), ("y", x1, y0, y1, (x1 - half, x1))]
    out = []
    for axis, fixed, lo, hi, (t0, t1) in edges:
        gaps = sorted(d.span() for d in room.doors
                      if d.axis == axis and abs((d.center[1] if axis == "x" else d.center[0]) - fixed) < 1e-6)
        cuts, cur = [], lo
        for a, b in gaps:
            cuts.append((cur, a, 0.0, height, True))
            cuts.append((a, b, DOOR_HEIGHT, height, False))
            cur = b
        cuts.append((cur, hi, 0.0, height, True))
        for a, b, z0, z1, col in cuts:
            if b - a < 1e-6:
                continue
            if axis == "x":
                out.append(((a, b, t0, t1, z0, z1), col))
            else:
                out.append(((t0, t1, a, b, z0, z1), col))
    return out


def room_parts(room: Room, half: float, height: float, ceiling: bool):
    """{"floor": [part], "walls": [parts], "ceiling": [part]} in world coordinates."""
    x0, y0, x1, y1 = room.rect
    parts = {"floor": [block(x0, x1, y0, y1, -0.02, 0.0)],
             "walls": [block(*b) for b, _ in wall_pieces(room, half, height)]}
    if ceiling:
        parts["ceiling"] = [block(x0, x1, y0, y1, height, height + 0.02)]
    return parts

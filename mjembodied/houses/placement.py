"""Object placement by room rules: floor objects, wall items, supports and what stands on them.

Objects get yaws that are multiples of 90 degrees, so their world bounding boxes are
axis-aligned and exact. Every floor placement is checked against: the room interior, the
keep-out zone in front of each door, the 3D boxes of everything already placed (no
interpenetration), and a walkway test — after dilating all floor footprints by the robot
radius, every door of the room must stay in one connected free region that still covers a
fair share of the room.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .categories import BUILDERS, ROOM_CONTENTS, get
from .floorplan import Room

CELL = 0.05          # occupancy grid resolution, m
ROBOT_RADIUS = 0.25  # half of the 0.5 m robot footprint
DOOR_ZONE = 0.9      # kept-free depth in front of a door, m
GAP = 0.02           # gap between objects and walls, m


@dataclass
class Placed:
    id: str
    category: str
    color: str
    room: str
    pos: tuple          # world (x, y, z) of the local origin (base centre)
    yaw: int            # degrees, multiple of 90
    size: tuple         # drawn (w, d, h)
    parts: dict         # slot -> list of trimesh parts (local frame)
    lo: np.ndarray      # local bounds
    hi: np.ndarray
    on: str = "floor"
    next_to: list = field(default_factory=list)

    @property
    def bbox(self) -> np.ndarray:
        """(2, 3) world AABB [[xmin, ymin, zmin], [xmax, ymax, zmax]]."""
        key = (self.pos, self.yaw)
        if getattr(self, "_key", None) != key:
            self._key, self._box = key, world_box(self.lo, self.hi, self.pos, self.yaw)
        return self._box


def world_box(lo, hi, pos, yaw) -> np.ndarray:
    corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
    c, s = np.cos(np.deg2rad(yaw)), np.sin(np.deg2rad(yaw))
    xy = corners @ np.array([[c, s], [-s, c]]) + np.asarray(pos[:2])
    xy = np.round(xy, 6)
    return np.array([[xy[:, 0].min(), xy[:, 1].min(), pos[2] + lo[2]],
                     [xy[:, 0].max(), xy[:, 1].max(), pos[2] + hi[2]]])


def boxes_overlap(a: np.ndarray, b: np.ndarray, tol: float = 1e-4) -> bool:
    return bool(np.all(a[0] < b[1] - tol) and np.all(b[0] < a[1] - tol))


class RoomPlacer:
    """Places the objects of one room. ``wall_half`` is half the wall thickness."""

    def __init__(self, room: Room, wall_half: float, rng: np.random.Generator, counters: dict):
        self.room, self.rng, self.counters = room, rng, counters
        x0, y0, x1, y1 = room.rect
        self.inner = (x0 + wall_half, y0 + wall_half, x1 - wall_half, y1 - wall_half)
        self.objects: list[Placed] = []
        self.zones = [self._door_zone(d) for d in room.doors]
        self.entries = [self._door_entry(d) for d in room.doors]
        ix0, iy0, ix1, iy1 = self.inner
        self.shape = (int(round((ix1 - ix0) / CELL)), int(round((iy1 - iy0) / CELL)))
        self.min_share = 0.2 if room.type in ("bathroom", "hallway") else 0.3

    # -- geometry helpers -------------------------------------------------------------------
    def _door_zone(self, door):
        x0, y0, x1, y1 = self.inner
        a, b = door.span()
        if door.axis == "x":
            inward = 1 if abs(door.center[1] - self.room.rect[1]) < 1e-6 else -1
            yy = y0 if inward > 0 else y1
            return (a - 0.15, min(yy, yy + inward * DOOR_ZONE), b + 0.15, max(yy, yy + inward * DOOR_ZONE))
        inward = 1 if abs(door.center[0] - self.room.rect[0]) < 1e-6 else -1
        xx = x0 if inward > 0 else x1
        return (min(xx, xx + inward * DOOR_ZONE), a - 0.15, max(xx, xx + inward * DOOR_ZONE), b + 0.15)

    def _door_entry(self, door):
        x0, y0, x1, y1 = self.inner
        off = ROBOT_RADIUS + 0.1
        cx, cy = door.center
        if door.axis == "x":
            return (cx, y0 + off if abs(cy - self.room.rect[1]) < 1e-6 else y1 - off)
        return (x0 + off if abs(cx - self.room.rect[0]) < 1e-6 else x1 - off, cy)

    def _inside(self, box) -> bool:
        x0, y0, x1, y1 = self.inner
        return (box[0, 0] >= x0 - 1e-6 and box[0, 1] >= y0 - 1e-6
                and box[1, 0] <= x1 + 1e-6 and box[1, 1] <= y1 + 1e-6)

    def _hits_zone(self, box) -> bool:
        return any(box[0, 0] < z[2] and z[0] < box[1, 0] and box[0, 1] < z[3] and z[1] < box[1, 1]
                   for z in self.zones)

    def _cells(self, box):
        x0, y0 = self.inner[:2]
        i0 = max(int(np.floor((box[0, 0] - x0) / CELL)), 0)
        j0 = max(int(np.floor((box[0, 1] - y0) / CELL)), 0)
        i1 = min(int(np.ceil((box[1, 0] - x0) / CELL)), self.shape[0])
        j1 = min(int(np.ceil((box[1, 1] - y0) / CELL)), self.shape[1])
        return i0, i1, j0, j1

    def occupancy(self, extra=None) -> np.ndarray:
        """(nx, ny) bool grid of floor footprints (rugs and wall-hung items excluded)."""
        occ = np.zeros(self.shape, bool)
        for o in self.objects + ([extra] if extra is not None else []):
            if o.on == "floor" and get(o.category).collide:
                i0, i1, j0, j1 = self._cells(o.bbox)
                occ[i0:i1, j0:j1] = True
        return occ

    def walkable(self, extra=None) -> bool:
        occ = self.occupancy(extra)
        r = int(np.ceil(ROBOT_RADIUS / CELL))
        pad = np.pad(occ, 1, constant_values=True)  # walls around the interior
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        blocked = ndimage.binary_dilation(pad, structure=(xx ** 2 + yy ** 2) <= r * r)[1:-1, 1:-1]
        free = ~blocked
        labels, _ = ndimage.label(free)
        x0, y0 = self.inner[:2]
        ids = set()
        for ex, ey in self.entries:
            i, j = int((ex - x0) / CELL), int((ey - y0) / CELL)
            i, j = min(max(i, 0), self.shape[0] - 1), min(max(j, 0), self.shape[1] - 1)
            if not free[i, j]:
                return False
            ids.add(labels[i, j])
        if len(ids) > 1:
            return False
        if not ids:  # no door (cannot happen in a generated house): the largest region counts
            counts = np.bincount(labels.ravel())[1:]
            return counts.size > 0 and counts.max() >= self.min_share * occ.size
        return np.count_nonzero(labels == ids.pop()) >= self.min_share * occ.size

    def fits(self, cand: Placed, all_objects, floor=True) -> bool:
        box = cand.bbox
        if not self._inside(box):
            return False
        if floor and self._hits_zone(box):
            return False
        for o in all_objects:
            if o.id == cand.on or cand.id == o.on:
                continue
            if boxes_overlap(box, o.bbox):
                return False
        if floor and cand.on == "floor" and get(cand.category).collide:
            return self.walkable(cand)
        return True

    # -- candidates -------------------------------------------------------------------------
    def make(self, category: str, **kw) -> Placed:
        cat = get(category)
        size = tuple(round(float(self.rng.uniform(*r)), 3) for r in cat.size)
        parts = BUILDERS[category](*size)
        bounds = np.array([p.bounds for p in parts["main"] + parts["accent"]])
        lo, hi = bounds[:, 0].min(0), bounds[:, 1].max(0)
        color = _pick(self.rng, cat.colors)
        return Placed("", category, color, self.room.id, (0.0, 0.0, 0.0), 0, size, parts,
                      np.round(lo, 6), np.round(hi, 6), **kw)

    def at(self, o: Placed, pos, yaw) -> Placed:
        o.pos = tuple(round(float(v), 4) for v in pos)
        o.yaw = int(yaw) % 360
        return o

    def against_wall(self, o: Placed, side: int, t: float, lift: float = 0.0):
        """Place with the back (local -y) against wall ``side`` (0=S,1=E,2=N,3=W) at fraction t."""
        x0, y0, x1, y1 = self.inner
        yaw = (0, 90, 180, 270)[side]
        back = -o.lo[1]  # distance from origin to the back face (local -y)
        half_w = max(-o.lo[0], o.hi[0])
        if side in (0, 2):
            lo_x, hi_x = x0 + half_w + GAP, x1 - half_w - GAP
            x = lo_x + t * max(hi_x - lo_x, 0)
            y = y0 + back + GAP if side == 0 else y1 - back - GAP
        else:
            lo_y, hi_y = y0 + half_w + GAP, y1 - half_w - GAP
            y = lo_y + t * max(hi_y - lo_y, 0)
            x = x1 - back - GAP if side == 1 else x0 + back + GAP
        return self.at(o, (x, y, lift), yaw)


def _ids(counters: dict, category: str) -> str:
    k = counters.get(category, 0)
    counters[category] = k + 1
    return f"{category}_{k}"


def place_room(placer: RoomPlacer, all_objects: list, tries: int = 60) -> None:
    """Fill ``placer.room`` following ``ROOM_CONTENTS``; appends to ``all_objects``."""
    rng = placer.rng
    for category, lo, hi in ROOM_CONTENTS[placer.room.type]:
        n = int(rng.integers(lo, hi + 1))
        for _ in range(n):
            o = placer.make(category)
            if _PLACE[get(category).placement](placer, o, all_objects, tries):
                o.id = _ids(placer.counters, category)
                placer.objects.append(o)
                all_objects.append(o)


# One function per ``Category.placement`` kind: ``(placer, o, all_objects, tries) -> bool``
# tries up to ``tries`` poses for ``o`` and leaves it at the first that fits.

def _on_rug(placer, o, all_objects, tries) -> bool:
    """On the room's rug (coffee tables), else in the room centre."""
    rugs = [r for r in placer.objects if r.category == "rug"]
    if rugs:
        r = rugs[0]
        box = r.bbox
        o.on = r.id
        for _ in range(tries):
            yaw = r.yaw + 90 * int(placer.rng.integers(2)) * 2
            cx = (box[0, 0] + box[1, 0]) / 2 + float(placer.rng.uniform(-0.2, 0.2))
            cy = (box[0, 1] + box[1, 1]) / 2 + float(placer.rng.uniform(-0.2, 0.2))
            placer.at(o, (cx, cy, box[1, 2]), yaw)
            if _within(o.bbox, box) and placer.fits(o, all_objects):
                return True
        o.on = "floor"
    return _center(placer, o, all_objects, tries)


def _at_wall(placer, o, all_objects, tries) -> bool:
    """Back to a random wall ("wall": anywhere along it; "corner": at one of its ends)."""
    corner = get(o.category).placement == "corner"
    for _ in range(tries):
        side = int(placer.rng.integers(4))
        t = float(placer.rng.integers(2)) if corner else float(placer.rng.random())
        placer.against_wall(o, side, t)
        if placer.fits(o, all_objects):
            return True
    return False


def _center(placer, o, all_objects, tries) -> bool:
    """Near the room centre, long side along the room's long side."""
    x0, y0, x1, y1 = placer.inner
    long_x = (x1 - x0) >= (y1 - y0)
    for _ in range(tries):
        yaw = (0 if long_x else 90) + 180 * int(placer.rng.integers(2))
        if o.hi[0] - o.lo[0] < o.hi[1] - o.lo[1]:
            yaw += 90
        cx = (x0 + x1) / 2 + float(placer.rng.uniform(-0.5, 0.5))
        cy = (y0 + y1) / 2 + float(placer.rng.uniform(-0.5, 0.5))
        placer.at(o, (cx, cy, 0.0), yaw)
        if placer.fits(o, all_objects):
            return True
    return False


def _free(placer, o, all_objects, tries) -> bool:
    """Anywhere at least 0.5 m inside the walls, front toward the room centre."""
    x0, y0, x1, y1 = placer.inner
    for _ in range(tries):
        cx = float(placer.rng.uniform(x0 + 0.5, x1 - 0.5))
        cy = float(placer.rng.uniform(y0 + 0.5, y1 - 0.5))
        ang = np.degrees(np.arctan2((y0 + y1) / 2 - cy, (x0 + x1) / 2 - cx))
        yaw = int(round((ang - 90) / 90.0)) * 90  # front (+y local) toward the room centre
        placer.at(o, (cx, cy, 0.0), yaw)
        if placer.fits(o, all_objects):
            return True
    return False


def _around(placer, o, all_objects, tries) -> bool:
    """Facing a support from one of its sides (chairs at tables; only the front of a desk)."""
    sups = _supports(placer, o)
    if not sups:
        return False
    for _ in range(tries):
        s = _pick(placer.rng, sups)
        box = s.bbox
        if s.category == "desk":
            sides = [(s.yaw // 90 + 2) % 4]  # the desk's front
        else:
            sides = [0, 1, 2, 3]
        side = sides[int(placer.rng.integers(len(sides)))]
        # side k of the support: the chair stands beyond that side, facing the support
        front = o.hi[1]
        t = float(placer.rng.uniform(0.15, 0.85))
        if side in (0, 2):  # south / north of the support
            cx = box[0, 0] + t * (box[1, 0] - box[0, 0])
            cy = box[0, 1] - front - 0.04 if side == 0 else box[1, 1] + front + 0.04
        else:
            cy = box[0, 1] + t * (box[1, 1] - box[0, 1])
            cx = box[1, 0] + front + 0.04 if side == 1 else box[0, 0] - front - 0.04
        placer.at(o, (cx, cy, 0.0), 90 * side)
        o.next_to = [s.id]
        if placer.fits(o, all_objects):
            return True
    o.next_to = []
    return False


def _beside(placer, o, all_objects, tries) -> bool:
    """Against the same wall as the room's first support (the bed), left or right of it."""
    sups = _supports(placer, o)
    if not sups:
        return False
    b = sups[0]
    side = b.yaw // 90
    bb = b.bbox
    hw = (o.hi[0] - o.lo[0]) / 2
    gap = 0.05
    for _ in range(tries):
        placer.against_wall(o, side, 0.0)
        left = int(placer.rng.integers(2))
        px, py, pz = o.pos
        if side in (0, 2):
            px = bb[0, 0] - hw - gap if left else bb[1, 0] + hw + gap
        else:
            py = bb[0, 1] - hw - gap if left else bb[1, 1] + hw + gap
        placer.at(o, (px, py, pz), o.yaw)
        if placer.fits(o, all_objects):
            o.next_to = [b.id]
            return True
    return False


def _wall_hung(placer, o, all_objects, tries) -> bool:
    """On a wall, clear of doors: first tries above the bathroom sink, then anywhere."""
    sinks = [s for s in placer.objects if s.category == "bathroom_sink"]
    o.on = "wall"
    for k in range(tries):
        if sinks and k < 3:
            s = sinks[0]
            side = s.yaw // 90
            placer.against_wall(o, side, 0.5, lift=1.2)
            px, py, _ = o.pos
            if side in (0, 2):
                px = s.pos[0]
            else:
                py = s.pos[1]
            placer.at(o, (px, py, 1.2), o.yaw)
        else:
            placer.against_wall(o, int(placer.rng.integers(4)), float(placer.rng.random()), lift=1.15)
        if not placer._hits_zone(o.bbox) and placer.fits(o, all_objects, floor=False):
            return True
    return False


def _on_support(placer, o, all_objects, tries) -> bool:
    """On the top surface of a support, inset from its edges (televisions centred)."""
    sups = _supports(placer, o)
    if not sups:
        return False
    for _ in range(tries):
        s = _pick(placer.rng, sups)
        scat = get(s.category)
        box = s.bbox
        inset = scat.top[1]
        ztop = s.pos[2] + s.size[2] * scat.top[0]
        yaw = s.yaw
        if o.category not in ("television", "microwave", "laptop"):
            yaw = s.yaw + 90 * int(placer.rng.integers(4))
        placer.at(o, (0, 0, ztop), yaw)
        ob = o.bbox
        w, d = ob[1, 0] - ob[0, 0], ob[1, 1] - ob[0, 1]
        ax0, ax1 = box[0, 0] + inset + w / 2, box[1, 0] - inset - w / 2
        ay0, ay1 = box[0, 1] + inset + d / 2, box[1, 1] - inset - d / 2
        if ax1 < ax0 or ay1 < ay0:
            continue
        if o.category == "television":
            cx, cy = (ax0 + ax1) / 2, (ay0 + ay1) / 2
        else:
            cx, cy = float(placer.rng.uniform(ax0, ax1)), float(placer.rng.uniform(ay0, ay1))
        # the local origin is not the bbox centre: shift by the centre offset
        off = (ob[0] + ob[1]) / 2
        placer.at(o, (cx - off[0], cy - off[1], ztop), yaw)
        o.on = s.id
        if placer.fits(o, all_objects, floor=False):
            return True
    o.on = "floor"
    return False


def _supports(placer, o) -> list:
    """Objects already in the room that ``o``'s category may stand on / beside / around."""
    return [s for s in placer.objects if s.category in get(o.category).supports]


def _pick(rng, items):
    return items[int(rng.integers(len(items)))]


_PLACE = {"rug": _on_rug, "wall": _at_wall, "corner": _at_wall, "center": _center, "free": _free,
          "around": _around, "beside": _beside, "wall_hung": _wall_hung, "on": _on_support}


def _within(inner: np.ndarray, outer: np.ndarray) -> bool:
    return bool(np.all(inner[0, :2] >= outer[0, :2] - 1e-6) and np.all(inner[1, :2] <= outer[1, :2] + 1e-6))


def relate(objects: list[Placed], max_gap: float = 0.3, max_n: int = 4) -> None:
    """Fill ``next_to``: same-room objects within ``max_gap`` m (box to box), nearest first,
    excluding support pairs (those are ``on``)."""
    for a in objects:
        near = []
        for b in objects:
            if b is a or b.room != a.room or a.on == b.id or b.on == a.id:
                continue
            if a.category == "rug" or b.category == "rug":
                continue
            ba, bb = a.bbox, b.bbox
            gap = np.maximum(0.0, np.maximum(ba[0] - bb[1], bb[0] - ba[1]))
            dist = float(np.linalg.norm(gap))
            if dist <= max_gap:
                near.append((dist, b.id))
        keep = [i for _, i in sorted(near)[:max_n]]
        for i in a.next_to:
            if i not in keep:
                keep.insert(0, i)
        a.next_to = keep[:max_n]

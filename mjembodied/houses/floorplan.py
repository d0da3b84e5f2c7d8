"""Floorplans: room types, rectangular rooms tiling the house, doors between them.

Pipeline (after ProcTHOR): room spec (types and target areas) → floorplan (recursive slicing of
the house rectangle, with a hallway strip when there are 5+ rooms) → doors (a spanning tree of
the room adjacency graph rooted at the hallway or living room, so every room is reachable,
plus a few extra doors between open-plan rooms; bathrooms stay leaves). All choices come from
the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ROOM_TYPES = ("living_room", "kitchen", "bedroom", "bathroom", "dining_room", "office",
              "hallway")
# target floor area range per room type, m^2
AREAS = {"living_room": (16.0, 24.0), "kitchen": (9.0, 13.0), "bedroom": (10.0, 15.0),
         "bathroom": (5.0, 7.0), "dining_room": (10.0, 14.0), "office": (8.0, 11.0)}
HALL_WIDTH = (1.5, 1.8)
DOOR_WIDTH = (0.9, 1.0)
DOOR_MARGIN = 0.35  # from a door edge to the nearest wall corner, m
MIN_SHARED = DOOR_WIDTH[1] + 2 * DOOR_MARGIN
OPEN_PLAN = {frozenset(p) for p in (("living_room", "dining_room"), ("kitchen", "dining_room"),
                                    ("living_room", "kitchen"), ("living_room", "office"))}


@dataclass
class Door:
    id: str
    rooms: tuple[str, str]
    center: tuple[float, float]
    width: float
    axis: str  # "x": the wall runs along x (normal is ±y); "y": the wall runs along y

    def span(self) -> tuple[float, float]:
        c = self.center[0] if self.axis == "x" else self.center[1]
        return c - self.width / 2, c + self.width / 2


@dataclass
class Room:
    id: str
    type: str
    rect: tuple[float, float, float, float]  # x0, y0, x1, y1 (wall centre lines)
    doors: list[Door] = field(default_factory=list)

    @property
    def polygon(self) -> list[list[float]]:
        x0, y0, x1, y1 = self.rect
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    @property
    def area(self) -> float:
        x0, y0, x1, y1 = self.rect
        return (x1 - x0) * (y1 - y0)


def room_types(rng: np.random.Generator, n: int) -> list[str]:
    """Room types for an ``n``-room house (3..8): a living room, kitchen, bedroom and bathroom
    first, a hallway from 5 rooms on, then dining room / office / more bedrooms."""
    if not 3 <= n <= 8:
        raise ValueError(f"n_rooms must be in 3..8, got {n}")
    types = ["living_room", "kitchen", "bedroom"]
    if n >= 4:
        types.append("bathroom")
    if n >= 5:
        types.append("hallway")
    extras = ["dining_room", "office", "bedroom", "bathroom"]
    rng.shuffle(extras)
    extras.sort(key=lambda t: (t == "bathroom") + 0.5 * (t == "bedroom"))
    types += extras[: n - len(types)]
    if n == 3 and rng.random() < 0.5:
        types[2] = ["office", "dining_room", "bathroom"][int(rng.integers(3))]
    return types


def _slice(rect, items, rng):
    """Recursively cut ``rect`` into one rectangle per (type, area) item, areas proportional."""
    if len(items) == 1:
        return [(items[0][0], rect)]
    x0, y0, x1, y1 = rect
    total = sum(a for _, a in items)
    best, k = 1e9, 1
    for i in range(1, len(items)):  # balanced split point
        d = abs(sum(a for _, a in items[:i]) - total / 2)
        if d < best:
            best, k = d, i
    frac = sum(a for _, a in items[:k]) / total
    if (x1 - x0) >= (y1 - y0):
        xm = x0 + frac * (x1 - x0)
        a, b = (x0, y0, xm, y1), (xm, y0, x1, y1)
    else:
        ym = y0 + frac * (y1 - y0)
        a, b = (x0, y0, x1, ym), (x0, ym, x1, y1)
    return _slice(a, items[:k], rng) + _slice(b, items[k:], rng)


def _snap(v: float) -> float:
    return round(v / 0.05) * 0.05


MIN_SIDE = 2.2      # shortest room side, m (bathrooms: 1.9)
MAX_ASPECT = 2.4    # longest / shortest side of a non-hallway room


def layout(rng: np.random.Generator, types: list[str], tries: int = 200) -> list[Room]:
    """Rectangular rooms (ids ``room_0``..) tiling a house whose lower-left corner is (0, 0).

    Candidate layouts are drawn until every room has sides >= ``MIN_SIDE`` and an aspect
    ratio <= ``MAX_ASPECT`` (the hallway excepted).
    """
    for _ in range(tries):
        rooms = _layout_once(rng, types)
        if all(_good_shape(r) for r in rooms):
            return rooms
    raise RuntimeError(f"no acceptable floorplan for room types {types} in {tries} tries")


def _good_shape(r: "Room") -> bool:
    if r.type == "hallway":
        return True
    x0, y0, x1, y1 = r.rect
    lo, hi = sorted((x1 - x0, y1 - y0))
    return lo >= (1.9 if r.type == "bathroom" else MIN_SIDE) and hi / lo <= MAX_ASPECT


def _layout_once(rng: np.random.Generator, types: list[str]) -> list["Room"]:
    items = [(t, float(rng.uniform(*AREAS[t]))) for t in types if t != "hallway"]
    order = rng.permutation(len(items))
    items = [items[i] for i in order]
    rooms: list[tuple[str, tuple]] = []
    if "hallway" in types:
        south, north = items[: len(items) // 2], items[len(items) // 2:]
        d1, d2 = (float(rng.uniform(3.2, 4.4)) for _ in range(2))
        width = max(sum(a for _, a in south) / d1, sum(a for _, a in north) / d2)
        d1 = max(sum(a for _, a in south) / width, 2.6)
        d2 = max(sum(a for _, a in north) / width, 2.6)
        hall = float(rng.uniform(*HALL_WIDTH))
        rooms += _slice((0.0, 0.0, width, d1), south, rng)
        rooms.append(("hallway", (0.0, d1, width, d1 + hall)))
        rooms += _slice((0.0, d1 + hall, width, d1 + hall + d2), north, rng)
    else:
        total = sum(a for _, a in items)
        aspect = float(rng.uniform(1.0, 1.6))
        w = float(np.sqrt(total * aspect))
        rooms += _slice((0.0, 0.0, w, total / w), items, rng)
    out = []
    for i, (t, r) in enumerate(rooms):
        out.append(Room(f"room_{i}", t, tuple(_snap(v) for v in r)))
    return out


def shared_edge(a: Room, b: Room):
    """(axis, fixed coordinate, lo, hi) of the wall segment two rooms share, or None."""
    ax0, ay0, ax1, ay1 = a.rect
    bx0, by0, bx1, by1 = b.rect
    for fixed_a, fixed_b in ((ay1, by0), (ay0, by1)):
        if abs(fixed_a - fixed_b) < 1e-6:
            lo, hi = max(ax0, bx0), min(ax1, bx1)
            if hi - lo > 1e-6:
                return "x", fixed_a, lo, hi
    for fixed_a, fixed_b in ((ax1, bx0), (ax0, bx1)):
        if abs(fixed_a - fixed_b) < 1e-6:
            lo, hi = max(ay0, by0), min(ay1, by1)
            if hi - lo > 1e-6:
                return "y", fixed_a, lo, hi
    return None


def add_doors(rng: np.random.Generator, rooms: list[Room]) -> list[Door]:
    """Doors on a random spanning tree of the adjacency graph (plus open-plan extras)."""
    by_id = {r.id: r for r in rooms}
    edges = {}
    for i, a in enumerate(rooms):
        for b in rooms[i + 1:]:
            e = shared_edge(a, b)
            if e is not None and e[3] - e[2] >= MIN_SHARED:
                edges[(a.id, b.id)] = e
    hub = next((r for r in rooms if r.type == "hallway"),
               next(r for r in rooms if r.type == "living_room"))
    weight = {k: float(rng.random()) for k in edges}
    for (a, b) in edges:
        ta, tb = by_id[a].type, by_id[b].type
        if "hallway" in (ta, tb):
            weight[(a, b)] -= 1.0
        if "bathroom" in (ta, tb):
            weight[(a, b)] += 0.5
    tree, seen = [], {hub.id}
    while len(seen) < len(rooms):
        cand = [(w, k) for k, w in weight.items()
                if (k[0] in seen) != (k[1] in seen)
                and by_id[k[0] if k[0] in seen else k[1]].type != "bathroom"]
        if not cand:  # only reachable through a bathroom
            cand = [(w, k) for k, w in weight.items() if (k[0] in seen) != (k[1] in seen)]
        if not cand:
            raise RuntimeError("floorplan is disconnected (no shared wall long enough for a door)")
        _, k = min(cand)
        tree.append(k)
        seen.update(k)
    extra = [k for k in sorted(edges) if k not in tree
             and frozenset((by_id[k[0]].type, by_id[k[1]].type)) in OPEN_PLAN
             and rng.random() < 0.6]
    doors = []
    for k in tree + extra:
        axis, fixed, lo, hi = edges[k]
        width = _snap(float(rng.uniform(*DOOR_WIDTH)))
        c = float(rng.uniform(lo + DOOR_MARGIN + width / 2, hi - DOOR_MARGIN - width / 2))
        c = round(c, 2)
        center = (c, fixed) if axis == "x" else (fixed, c)
        d = Door(f"door_{len(doors)}", k, center, width, axis)
        doors.append(d)
        by_id[k[0]].doors.append(d)
        by_id[k[1]].doors.append(d)
    return doors

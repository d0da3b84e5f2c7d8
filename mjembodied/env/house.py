"""House folders: resolve a shipped name or a folder path, read ``house.json`` semantics.

A house folder holds ``house.xml`` + ``house.json`` (+ ``meshes/``, ``textures/``). Shipped
houses live in ``scenes_mjcf/<name>/`` (installed as ``mjembodied.scenes_mjcf``).
"""

from __future__ import annotations

import difflib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def shipped_dir() -> Path:
    from .. import scenes_mjcf  # noqa: PLC0415 - package data folder
    return Path(scenes_mjcf.__file__).parent


def shipped_houses() -> list[str]:
    """Names of the houses shipped in ``scenes_mjcf/`` (folders holding a house.xml), sorted."""
    root = shipped_dir()
    return sorted(p.name for p in root.iterdir()
                  if p.is_dir() and (p / "house.xml").is_file() and (p / "house.json").is_file())


def default_house() -> str:
    names = shipped_houses()
    if not names:
        raise ValueError("no house given and no shipped house found in scenes_mjcf/; pass "
                         "house=<folder with house.xml and house.json>")
    return names[0]


def resolve_house(house) -> Path:
    """Folder of ``house``: a shipped house name or a path to a house folder (or its house.xml)."""
    if house is None:
        house = default_house()
    path = Path(house)
    if path.name == "house.xml" and path.is_file():
        path = path.parent
    if path.is_dir():
        missing = [f for f in ("house.xml", "house.json") if not (path / f).is_file()]
        if missing:
            raise ValueError(f"house folder {path} lacks {', '.join(missing)}; a house folder "
                             "holds house.xml and house.json (mjembodied house build --out DIR)")
        return path.resolve()
    names = shipped_houses()
    if str(house) in names:
        return shipped_dir() / str(house)
    close = difflib.get_close_matches(str(house), names, n=3, cutoff=0.4)
    hint = f"did you mean {', '.join(map(repr, close))}?" if close else \
        f"shipped houses: {names}" if names else "no houses are shipped yet"
    raise ValueError(f"unknown house {house!r}: not a folder and not a shipped house; {hint} "
                     "(or pass the path of a house folder)")


@dataclass
class HouseObject:
    """One ``house.json`` object record (bbox as min/max corners, metres)."""
    id: str
    category: str
    color: str
    room: str
    pos: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    geoms: list[str]
    textures: list[str]
    on: str | None
    next_to: list[str]


@dataclass
class Room:
    id: str
    type: str
    polygon: np.ndarray  # (K, 2) float
    doors: list = field(default_factory=list)

    def contains(self, xy) -> np.ndarray:
        """Boolean mask: which of the points ``xy`` (..., 2) lie inside the polygon."""
        from matplotlib.path import Path as MplPath
        pts = np.asarray(xy, dtype=float)
        flat = pts.reshape(-1, 2)
        inside = MplPath(self.polygon).contains_points(flat, radius=1e-9)
        return inside.reshape(pts.shape[:-1])


def _bbox(rec) -> tuple[np.ndarray, np.ndarray]:
    bb = rec.get("bbox")
    pos = np.asarray(rec.get("pos", [0, 0, 0]), dtype=float)
    if isinstance(bb, dict):
        if "min" in bb and "max" in bb:
            return np.asarray(bb["min"], float), np.asarray(bb["max"], float)
        if "center" in bb and "size" in bb:
            c, s = np.asarray(bb["center"], float), np.asarray(bb["size"], float)
            return c - s / 2, c + s / 2
    arr = np.asarray(bb if bb is not None else [], dtype=float)
    if arr.shape == (2, 3):
        return arr[0], arr[1]
    if arr.shape == (6,):
        return arr[:3], arr[3:]
    if arr.shape == (3,):  # sizes around pos
        return pos - arr / 2, pos + arr / 2
    return pos.copy(), pos.copy()


@dataclass
class HouseInfo:
    """Semantics of a house folder (``house.json``)."""
    name: str
    folder: Path
    rooms: list[Room]
    objects: list[HouseObject]

    @classmethod
    def load(cls, folder) -> "HouseInfo":
        folder = Path(folder)
        try:
            data = json.loads((folder / "house.json").read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{folder / 'house.json'} is not valid JSON: {e}") from e
        return cls.from_dict(data, folder)

    @classmethod
    def from_dict(cls, data: dict, folder=None) -> "HouseInfo":
        """From the ``house.json`` dict (``folder`` only for messages and the name)."""
        folder = Path(folder) if folder is not None else Path(str(data.get("name", "house")))
        for key in ("rooms", "objects"):
            if key not in data:
                raise ValueError(f"{folder / 'house.json'} has no {key!r} list")
        rooms = [Room(str(r["id"]), str(r.get("type", r["id"])).replace("_", " "),
                      np.asarray(r["polygon"], dtype=float).reshape(-1, 2), list(r.get("doors", [])))
                 for r in data["rooms"]]
        objects = []
        for r in data["objects"]:
            lo, hi = _bbox(r)
            objects.append(HouseObject(
                id=str(r["id"]), category=str(r["category"]).replace("_", " "),
                color=str(r.get("color", "")), room=str(r.get("room", "")),
                pos=np.asarray(r.get("pos", (lo + hi) / 2), dtype=float), bbox_min=lo, bbox_max=hi,
                geoms=list(r.get("geoms", [])), textures=list(r.get("textures", [])),
                on=r.get("on") or None, next_to=list(r.get("next_to") or [])))
        return cls(name=str(data.get("name", folder.name)), folder=folder, rooms=rooms,
                   objects=objects)

    def room(self, room_id: str) -> Room | None:
        return next((r for r in self.rooms if r.id == room_id), None)

    def object(self, obj_id: str) -> HouseObject | None:
        return next((o for o in self.objects if o.id == obj_id), None)

    def room_at(self, xy) -> str | None:
        """Id of the room containing point ``xy`` (2,), or None."""
        for r in self.rooms:
            if r.contains(np.asarray(xy, float)[None])[0]:
                return r.id
        return None

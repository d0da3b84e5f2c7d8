"""``generate(seed, **options)`` → :class:`House`; ``House.save(dir)`` writes the folder.

A house in memory holds its rooms, doors and placed objects; :meth:`House.files` renders
the whole folder to bytes (``house.xml``, ``house.json``, ``meshes/*.obj``,
``textures/*.png``) with fixed float formatting and PNG settings, so equal seed and options
give byte-identical folders.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from . import floorplan, mjcf, placement, texgen
from .categories import get
from .meshgen import flat_uv_mesh, obj_text
from .options import HouseOptions
from .palette import PALETTE, rgb
from .structure import room_parts

FORMAT_VERSION = 1
# Bump whenever the same seed and options would give a different house: cached folders are
# keyed by it, so a new generator never serves houses built by an old one.
GENERATOR_VERSION = 1

FLOOR_STYLE = {"living_room": ("parquet", "carpet"), "bedroom": ("parquet", "carpet"),
               "office": ("parquet", "carpet"), "dining_room": ("parquet", "tiles"),
               "hallway": ("parquet", "tiles"), "kitchen": ("tiles",), "bathroom": ("tiles",)}
FLOOR_TONES = [(0.62, 0.45, 0.3), (0.5, 0.36, 0.24), (0.72, 0.6, 0.45), (0.55, 0.55, 0.52),
               (0.78, 0.76, 0.72), (0.45, 0.4, 0.38), (0.68, 0.52, 0.36)]
WALL_TONES = [(0.9, 0.88, 0.82), (0.86, 0.9, 0.88), (0.9, 0.85, 0.78), (0.84, 0.86, 0.92),
              (0.92, 0.9, 0.9), (0.88, 0.84, 0.86), (0.8, 0.84, 0.78)]


@dataclass
class House:
    seed: int
    options: HouseOptions
    rooms: list
    doors: list
    objects: list
    cameras: list  # (name, room id, (x, y, z), yaw_deg)

    # -- serialisation ------------------------------------------------------------------------
    def meta(self) -> dict:
        """The ``house.json`` document."""
        rooms = [{"id": r.id, "type": r.type, "polygon": _r(r.polygon),
                  "doors": [{"id": d.id, "to": d.rooms[1] if d.rooms[0] == r.id else d.rooms[0],
                             "center": _r(d.center), "width": _r(d.width), "axis": d.axis}
                            for d in r.doors]} for r in self.rooms]
        objects = []
        for o in self.objects:
            objects.append({"id": o.id, "category": o.category, "color": o.color, "room": o.room,
                            "pos": _r(o.pos), "bbox": _r(o.bbox.tolist()),
                            "geoms": mjcf.object_geoms(o), "textures": mjcf.object_textures(o),
                            "on": o.on, "next_to": list(o.next_to)})
        x1 = max(r.rect[2] for r in self.rooms)
        y1 = max(r.rect[3] for r in self.rooms)
        return {"format_version": FORMAT_VERSION, "generator_version": GENERATOR_VERSION,
                "seed": self.seed,
                "options": self.options.to_dict(), "options_digest": self.options.digest(),
                "rooms": rooms, "objects": objects,
                "doors": [{"id": d.id, "rooms": list(d.rooms), "center": _r(d.center),
                           "width": _r(d.width), "axis": d.axis, "height": mjcf.DOOR_HEIGHT}
                          for d in self.doors],
                "bounds": _r([[0.0, 0.0], [x1, y1]]),
                "floor_z": 0.0, "ceiling_height": self.options.ceiling_height,
                "wall_thickness": self.options.wall_thickness,
                "cameras": [{"name": n, "room": rid, "pos": _r(p), "yaw_deg": int(y),
                             "fovy": mjcf.CAMERA_FOVY} for n, rid, p, y in self.cameras],
                "palette": {k: list(v) for k, v in PALETTE.items()}}

    def files(self) -> dict[str, bytes]:
        """Every file of the house folder: relative path → bytes."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, _crc(self.options.digest()), 7]))
        out: dict[str, bytes] = {}
        meshes, textures = [], []
        opt = self.options
        for room in self.rooms:
            parts = room_parts(room, opt.wall_thickness / 2, opt.ceiling_height, opt.ceiling)
            for slot, plist in parts.items():
                name = f"{room.id}.{slot}"
                v, n, uv = flat_uv_mesh(plist, 1.0)
                out[f"meshes/{name}.obj"] = obj_text(v, n, uv, name).encode()
                meshes.append(name)
                out[f"textures/{name}.png"] = _png(_room_texture(room, slot, rng, opt.room_texture_size))
                textures.append(name)
        for o in self.objects:
            cat = get(o.category)
            w, d, h = o.size
            scale = max(w, d, h)
            for slot in ("main", "accent"):
                name = f"{o.id}.{slot}"
                v, n, uv = flat_uv_mesh(o.parts[slot], scale)
                out[f"meshes/{name}.obj"] = obj_text(v, n, uv, name).encode()
                if slot == "main":
                    img = texgen.colored(cat.main, rgb(o.color), rng, opt.object_texture_size)
                else:
                    img = texgen.colored(cat.accent, cat.accent_rgb, rng, opt.object_texture_size)
                out[f"textures/{name}.png"] = _png(img)
        out["house.xml"] = mjcf.build_xml(self).encode()
        out["house.json"] = (json.dumps(self.meta(), indent=1) + "\n").encode()
        return out

    def save(self, out_dir) -> Path:
        """Write the house folder to ``out_dir`` (atomically: built beside it, then renamed).

        An existing ``out_dir`` is replaced only if it is empty or a house folder (has
        ``house.json``); anything else raises instead of deleting a user's files.
        """
        out_dir = Path(out_dir).resolve()
        if out_dir.exists() and any(out_dir.iterdir()) and not (out_dir / "house.json").is_file():
            raise ValueError(f"{out_dir} exists and is not a house folder; choose an empty or new folder")
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
        try:
            for rel, blob in self.files().items():
                p = tmp / rel
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_bytes(blob)
            if out_dir.exists():
                old = out_dir.parent / f".{out_dir.name}.old.{os.getpid()}"
                os.replace(out_dir, old)
                os.replace(tmp, out_dir)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, out_dir)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return out_dir

    def compile(self):
        """The compiled ``mujoco.MjModel`` (from in-memory files; nothing written)."""
        import mujoco
        files = self.files()
        assets = {k: v for k, v in files.items() if k != "house.xml"}
        return mujoco.MjModel.from_xml_string(files["house.xml"].decode(), assets)


def _crc(s: str) -> int:
    return zlib.crc32(s.encode())


def _r(x, nd=4):
    if isinstance(x, (list, tuple)):
        return [_r(v, nd) for v in x]
    return round(float(x), nd) + 0.0


def _png(img: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(img, "RGB").save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def _room_texture(room, slot, rng, size):
    if slot == "floor":
        styles = FLOOR_STYLE[room.type]
        kind = styles[int(rng.integers(len(styles)))]
        tone = FLOOR_TONES[int(rng.integers(len(FLOOR_TONES)))]
    elif slot == "walls":
        kind = "tiles" if room.type == "bathroom" else ("stripes" if rng.random() < 0.25 else "paint")
        tone = WALL_TONES[int(rng.integers(len(WALL_TONES)))]
    else:
        kind, tone = "paint", (0.95, 0.95, 0.94)
    return texgen.colored(kind, tone, rng, size)


def generate(seed: int, **options) -> House:
    """Generate the house for ``seed`` (int >= 0) and ``options`` (see :class:`HouseOptions`)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    seed = int(seed)
    opt = options.pop("options", None)
    if opt is not None and options:
        raise ValueError("pass either options=HouseOptions(...) or keyword options, not both")
    opt = opt if opt is not None else HouseOptions.make(**options)
    rng = np.random.default_rng(np.random.SeedSequence([seed, _crc(opt.digest())]))
    n = opt.n_rooms if opt.n_rooms is not None else int(rng.integers(3, 9))
    types = floorplan.room_types(rng, n)
    rooms = floorplan.layout(rng, types)
    doors = floorplan.add_doors(rng, rooms)
    objects, counters = [], {}
    placers = []
    for room in rooms:
        p = placement.RoomPlacer(room, opt.wall_thickness / 2, rng, counters)
        placement.place_room(p, objects)
        placers.append(p)
    placement.relate(objects)
    cameras = [mjcf.room_camera(p) for p in placers]
    return House(seed, opt, rooms, doors, objects, cameras)

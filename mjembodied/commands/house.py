"""Build procedural houses and look at them.

  mjembodied house build --seed S --out DIR [--n-rooms N] [--shadowsize 1024] ...
      generates the house for seed S and writes the folder DIR (house.xml, house.json,
      meshes/, textures/) and the JSON result DIR/build.json (counts only, no timings, so
      equal seeds and options still give byte-identical folders).
  mjembodied house show DIR --out FILE.png
      writes a top-down map with room names and object boxes beside egocentric views
      from each room's camera, and FILE.json with a summary.
Train seeds are 0..9999, evaluation seeds 10000 and up (see mjembodied.houses).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

BUILD_DESCRIPTION = """Generate the house for --seed and write the folder --out DIR:
  house.xml   MJCF that loads with plain mujoco.MjModel.from_xml_path
  house.json  semantics: rooms (id, type, polygon, doors) and objects (id, category,
              colour, room, pos, bbox, geoms, textures, on, next_to)
  meshes/     one OBJ with UVs per object part; textures/ one PNG per object part
  build.json  the JSON result: counts only (no timings), so equal seed and options give a
              byte-identical folder
Visual defaults suit CPU rendering (no shadow map, no MSAA); the options below change them."""
SHOW_DESCRIPTION = """Draw a house at a glance: a top-down map (rooms with their names, doors,
object boxes in their colours, camera arrows) beside egocentric views from each room's
camera (1 m high, fovy 60). Writes FILE.png and the summary FILE.json."""

NAME = "house"
HELP = "build a procedural house (build) or draw an overview of one (show)"


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="action", required=True)
    raw = argparse.RawDescriptionHelpFormatter
    b = sub.add_parser("build", help="generate the house for a seed and save its folder",
                       formatter_class=raw, description=BUILD_DESCRIPTION)
    b.add_argument("--seed", type=int, required=True,
                   help="house seed, an int >= 0 (train on 0..9999, evaluate on 10000 and up)")
    b.add_argument("--out", required=True, metavar="DIR",
                   help="house folder to write; an existing house folder is replaced, any other "
                        "non-empty folder is refused")
    b.add_argument("--n-rooms", type=int, default=None, metavar="N",
                   help="number of rooms, 3..8 (default: drawn from the seed)")
    b.add_argument("--ceiling-height", type=float, default=None, metavar="M",
                   help="floor-to-ceiling height in metres, 2.2..4.0 (default 2.6)")
    b.add_argument("--object-texture-size", type=int, default=None, metavar="PX",
                   help="side of each object texture, a power of two 8..1024 (default 64)")
    b.add_argument("--room-texture-size", type=int, default=None, metavar="PX",
                   help="side of each floor / wall / ceiling texture, a power of two 8..1024 "
                        "(default 128)")
    b.add_argument("--shadowsize", type=int, default=None, metavar="PX",
                   help="shadow map size, e.g. 1024 with --cast-shadows (default 0: no shadow "
                        "map; shadows cost ~3x per frame on CPU)")
    b.add_argument("--offsamples", type=int, default=None, metavar="N",
                   help="offscreen MSAA samples, e.g. 4 (default 0: off, fastest on CPU)")
    b.add_argument("--max-lights", type=int, default=None, metavar="N",
                   help="at most N rooms (the largest) get a ceiling spot light, 0..7 (default 6: "
                        "OpenGL draws 8 lights, the headlight included)")
    b.add_argument("--cast-shadows", action="store_true",
                   help="ceiling lights cast shadows (needs --shadowsize > 0)")
    b.add_argument("--no-ceiling", action="store_true",
                   help="leave the ceilings (and lamp boxes) out, e.g. for views from above")
    s = sub.add_parser("show", help="write an overview PNG of a house folder",
                       formatter_class=raw, description=SHOW_DESCRIPTION)
    s.add_argument("house", help="a house folder, a shipped house name (e.g. eval_10002), or a "
                                 "seed (generated and cached on first use)")
    s.add_argument("--out", required=True, metavar="FILE.png",
                   help="PNG file to write; a JSON summary (rooms; objects with colour, room and "
                        "support) goes beside it as FILE.json")


def _options(args) -> dict:
    opts = {}
    for key in ("n_rooms", "ceiling_height", "object_texture_size", "room_texture_size",
                "shadowsize", "offsamples", "max_lights"):
        v = getattr(args, key)
        if v is not None:
            opts[key] = v
    if args.cast_shadows:
        opts["cast_shadows"] = True
    if args.no_ceiling:
        opts["ceiling"] = False
    return opts


def outputs(args) -> dict:
    """``build --out`` is a folder, ``show --out`` a PNG file (checked before any work)."""
    return {"out": "dir" if args.action == "build" else "file"}


def run(args) -> int:
    from .. import houses
    from ..io import write_json

    if args.action == "build":
        t0 = time.perf_counter()
        house = houses.generate(args.seed, **_options(args))
        folder = house.save(args.out)
        t1 = time.perf_counter()
        info = houses.validate(folder)
        model = info.model()
        result = {"folder": Path(folder).name, "seed": args.seed, "options": house.options.to_dict(),
                  "rooms": [[r["id"], r["type"]] for r in info.meta["rooms"]], "objects": len(info.meta["objects"]),
                  "categories": sorted({o["category"] for o in info.meta["objects"]}),
                  "ngeom": int(model.ngeom), "ntex": int(model.ntex),
                  "triangles": int(model.nmeshface),
                  "bytes": sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())}
        res = write_json(Path(folder) / "build.json", result)
        print(f"house seed {args.seed}: {len(info.meta['rooms'])} rooms, {len(info.meta['objects'])} objects, "
              f"generated+saved in {t1 - t0:.2f} s, "
              f"{result['triangles']} triangles, {result['bytes'] / 1e6:.2f} MB -> {folder}")
        print(f"result: {res}")
        return 0
    house = int(args.house) if args.house.isdigit() else args.house
    folder = houses.path(house)
    png = houses.show(folder, args.out)
    info = houses.validate(folder)
    summary = {"folder": str(folder), "png": str(png),
               "rooms": [[r["id"], r["type"]] for r in info.meta["rooms"]],
               "objects": [[o["id"], o["color"], o["room"], o["on"]] for o in info.meta["objects"]]}
    write_json(Path(png).with_suffix(".json"), summary)
    print(f"wrote {png}")
    return 0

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

import time
from pathlib import Path

NAME = "house"
HELP = "build a procedural house (build) or draw an overview of one (show)"


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="action", required=True)
    b = sub.add_parser("build", help="generate the house for a seed and save its folder")
    b.add_argument("--seed", type=int, required=True, help="house seed (train 0..9999, eval >= 10000)")
    b.add_argument("--out", required=True, help="house folder to write (replaced if it is a house folder)")
    b.add_argument("--n-rooms", type=int, default=None, help="rooms, 3..8 (default: drawn from the seed)")
    b.add_argument("--ceiling-height", type=float, default=None, help="m (default 2.6)")
    b.add_argument("--object-texture-size", type=int, default=None, help="px per object texture (default 64)")
    b.add_argument("--room-texture-size", type=int, default=None, help="px per floor/wall texture (default 128)")
    b.add_argument("--shadowsize", type=int, default=None, help="shadow map size (default 0: off)")
    b.add_argument("--offsamples", type=int, default=None, help="offscreen MSAA samples (default 0: off)")
    b.add_argument("--max-lights", type=int, default=None, help="rooms with a spot light, 0..7 (default 6)")
    b.add_argument("--cast-shadows", action="store_true", help="ceiling lights cast shadows")
    b.add_argument("--no-ceiling", action="store_true", help="leave the ceilings out")
    s = sub.add_parser("show", help="write an overview PNG of a house folder")
    s.add_argument("house", help="house folder, shipped house name, or seed")
    s.add_argument("--out", required=True, help="PNG file to write (a JSON summary goes beside it)")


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


def run(args) -> int:
    import sys
    try:
        return _run(args)
    except ValueError as e:  # bad seed / option / folder: say what and how to fix, no traceback
        print(f"error: {e}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from .. import houses
    from ._util import write_json

    if args.action == "build":
        t0 = time.perf_counter()
        house = houses.generate(args.seed, **_options(args))
        folder = house.save(args.out)
        t1 = time.perf_counter()
        info = houses.validate(folder)
        model = info.model()
        result = {"folder": Path(folder).name, "seed": args.seed, "options": house.options.to_dict(),
                  "rooms": [[r["id"], r["type"]] for r in info.rooms], "objects": len(info.objects),
                  "categories": sorted({o["category"] for o in info.objects}),
                  "ngeom": int(model.ngeom), "ntex": int(model.ntex),
                  "triangles": int(model.nmeshface),
                  "bytes": sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())}
        res = write_json(Path(folder) / "build.json", result)
        print(f"house seed {args.seed}: {len(info.rooms)} rooms, {len(info.objects)} objects, "
              f"generated+saved in {t1 - t0:.2f} s, "
              f"{result['triangles']} triangles, {result['bytes'] / 1e6:.2f} MB -> {folder}")
        print(f"result: {res}")
        return 0
    house = int(args.house) if args.house.isdigit() else args.house
    folder = houses.path(house)
    png = houses.show(folder, args.out)
    info = houses.validate(folder)
    summary = {"folder": str(folder), "png": str(png),
               "rooms": [[r["id"], r["type"]] for r in info.rooms],
               "objects": [[o["id"], o["color"], o["room"], o["on"]] for o in info.objects]}
    write_json(Path(png).with_suffix(".json"), summary)
    print(f"wrote {png}")
    return 0

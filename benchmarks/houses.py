"""House generator cost and size, and MuJoCo rendering cost inside the houses.

For each seed: time to generate the house (floorplan + placement), to serialise it (meshes,
PNG textures, MJCF, house.json) and to compile it with MuJoCo from those in-memory files;
rooms, objects, triangles, geoms, textures, folder bytes; and MuJoCo ms/frame for an RGB
egocentric view at 224x224 from every room camera (1 m up, fovy 60; default visual
settings: no shadow map, no MSAA). Prints a table and, with --out DIR, writes
DIR/houses_benchmark.json.

  python -m benchmarks.houses                   # 20 seeds (10000..10019)
  python -m benchmarks.houses --seeds 5 --frames 5
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import mjembodied  # noqa: F401  (selects the headless GL backend)
import mujoco
from mjembodied import houses
from mjembodied.render import Renderer


def measure(seed: int, frames: int, size: int, options: dict) -> dict:
    t0 = time.perf_counter()
    house = houses.generate(seed, **options)
    t1 = time.perf_counter()
    files = house.files()
    t2 = time.perf_counter()
    assets = {k: v for k, v in files.items() if k != "house.xml"}
    model = mujoco.MjModel.from_xml_string(files["house.xml"].decode(), assets)
    t3 = time.perf_counter()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with Renderer(model, size, size) as r:
        for cam in range(model.ncam):  # warm-up: texture upload, first-frame costs
            r.render(data, cam)
        t4 = time.perf_counter()
        for _ in range(frames):
            for cam in range(model.ncam):
                r.render(data, cam)
        t5 = time.perf_counter()
    return {"seed": seed, "rooms": len(house.rooms), "objects": len(house.objects),
            "triangles": int(model.nmeshface), "geoms": int(model.ngeom), "textures": int(model.ntex),
            "bytes": sum(len(v) for v in files.values()),
            "generate_s": t1 - t0, "serialise_s": t2 - t1, "compile_s": t3 - t2,
            "ms_per_frame": 1000 * (t5 - t4) / (frames * model.ncam)}


# (row key, header, width, format, scale) of the printed table
COLUMNS = [("seed", "seed", 6, "d", 1), ("rooms", "rooms", 5, "d", 1), ("objects", "objs", 5, "d", 1),
           ("triangles", "tris", 6, "d", 1), ("geoms", "geoms", 5, "d", 1), ("textures", "tex", 4, "d", 1),
           ("bytes", "MB", 5, ".2f", 1e-6), ("generate_s", "gen s", 6, ".2f", 1),
           ("serialise_s", "ser s", 6, ".2f", 1), ("compile_s", "comp s", 6, ".2f", 1),
           ("ms_per_frame", "ms/frame", 8, ".2f", 1)]


def _summary_fmt(key: str, fmt: str) -> str:
    if fmt != "d":
        return fmt
    return ".1f" if key in ("rooms", "objects") else ".0f"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20, help="number of seeds (default 20)")
    ap.add_argument("--first-seed", type=int, default=10000)
    ap.add_argument("--frames", type=int, default=10, help="frames per room camera (default 10)")
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--shadowsize", type=int, default=0, help="house option (default 0)")
    ap.add_argument("--out", help="folder for houses_benchmark.json")
    args = ap.parse_args(argv)
    opts = {"shadowsize": args.shadowsize, "cast_shadows": args.shadowsize > 0}
    rows = [measure(s, args.frames, args.size, opts)
            for s in tqdm(range(args.first_seed, args.first_seed + args.seeds), desc="houses")]
    summary = {key: {stat: float(getattr(np, stat)([r[key] for r in rows])) for stat in ("mean", "min", "max")}
               for key, *_ in COLUMNS[1:]}
    print(" ".join(f"{head:>{w}}" for _, head, w, _, _ in COLUMNS))
    for r in rows:
        print(" ".join(f"{r[key] * scale:>{w}{fmt}}" for key, _, w, fmt, scale in COLUMNS))
    print("-" * 84)
    for stat in ("mean", "min", "max"):
        print(f"{stat:>6} " + " ".join(f"{summary[key][stat] * scale:>{w}{_summary_fmt(key, fmt)}}"
                                       for key, _, w, fmt, scale in COLUMNS[1:]))
    gen_compile = np.array([r["generate_s"] + r["serialise_s"] + r["compile_s"] for r in rows])
    print(f"generate + serialise + compile: {gen_compile.mean():.2f} s mean ({gen_compile.max():.2f} max); "
          f"egocentric {args.size}x{args.size} RGB: {summary['ms_per_frame']['mean']:.2f} ms/frame mean "
          f"(shadowsize={args.shadowsize}, offsamples=0)")
    if args.out:
        from mjembodied.io import write_json
        write_json(Path(args.out) / "houses_benchmark.json",
                   {"args": vars(args), "rows": rows, "summary": summary})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

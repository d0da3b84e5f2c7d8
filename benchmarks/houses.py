"""House generator cost and size, and MuJoCo rendering cost inside the houses.

For each seed: time to generate the house (floorplan + placement), to serialise it (meshes,
PNG textures, MJCF, house.json) and to compile it with MuJoCo from those in-memory files;
rooms, objects, triangles, geoms, textures, folder bytes; and MuJoCo ms/frame for an RGB
egocentric view at 224x224 from every room camera (1 m up, fovy 60; default visual
settings: no shadow map, no MSAA). Prints a table and, with --out DIR, writes
DIR/houses_benchmark.json.

  python benchmarks/houses.py                   # 20 seeds (10000..10019)
  python benchmarks/houses.py --seeds 5 --frames 5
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
    cols = ["seed", "rooms", "objects", "triangles", "geoms", "textures", "bytes",
            "generate_s", "serialise_s", "compile_s", "ms_per_frame"]
    print(f"{'seed':>6} {'rooms':>5} {'objs':>5} {'tris':>6} {'geoms':>5} {'tex':>4} {'MB':>5} "
          f"{'gen s':>6} {'ser s':>6} {'comp s':>6} {'ms/frame':>8}")
    for r in rows:
        print(f"{r['seed']:>6} {r['rooms']:>5} {r['objects']:>5} {r['triangles']:>6} {r['geoms']:>5} "
              f"{r['textures']:>4} {r['bytes'] / 1e6:>5.2f} {r['generate_s']:>6.2f} {r['serialise_s']:>6.2f} "
              f"{r['compile_s']:>6.2f} {r['ms_per_frame']:>8.2f}")
    summary = {}
    for c in cols[1:]:
        v = np.array([r[c] for r in rows], float)
        summary[c] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
    print("-" * 84)
    for name in ("mean", "min", "max"):
        s = {c: summary[c][name] for c in cols[1:]}
        print(f"{name:>6} {s['rooms']:>5.1f} {s['objects']:>5.1f} {s['triangles']:>6.0f} {s['geoms']:>5.0f} "
              f"{s['textures']:>4.0f} {s['bytes'] / 1e6:>5.2f} {s['generate_s']:>6.2f} {s['serialise_s']:>6.2f} "
              f"{s['compile_s']:>6.2f} {s['ms_per_frame']:>8.2f}")
    gen_compile = np.array([r["generate_s"] + r["serialise_s"] + r["compile_s"] for r in rows])
    print(f"generate + serialise + compile: {gen_compile.mean():.2f} s mean ({gen_compile.max():.2f} max); "
          f"egocentric {args.size}x{args.size} RGB: {summary['ms_per_frame']['mean']:.2f} ms/frame mean "
          f"(shadowsize={args.shadowsize}, offsamples=0)")
    if args.out:
        from mjembodied.commands._util import write_json
        write_json(Path(args.out) / "houses_benchmark.json",
                   {"args": vars(args), "rows": rows, "summary": summary})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

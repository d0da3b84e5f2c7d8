"""Proxy-renderer speed on house views against MuJoCo (same views, same machine).

Prints per-view medians: MuJoCo RGB render (no shadows / MSAA), the proxy's rasterize
stage, full G-buffer build, cached re-shade forward + backward for one object texture and
for the texture covering most of the view, then batched re-shade throughput and memory.

    python -m benchmarks.proxy_speed --threads 1 --views 6 --out /tmp/speed
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time

import mjembodied  # noqa: F401
import mujoco
import numpy as np
import torch

if not __package__:  # run as a file: the sibling import below needs the package
    raise SystemExit("run it as a module from the repository root: python -m benchmarks.proxy_speed")
from benchmarks.proxy_fidelity import free_camera, house_dirs, random_views  # noqa: E402

from mjembodied.render import Renderer, get_texture  # noqa: E402
from mjembodied.render.proxy import GBuffer, ProxyRenderer, rasterize  # noqa: E402
from mjembodied.render.proxy.scene import gl_camera  # noqa: E402


def timeit(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def tensor_bytes(gb: GBuffer) -> int:
    n = sum(t.element_size() * t.nelement() for t in
            (gb.lit, gb.uv, gb.lod, gb.texture, gb.base, gb.depth, gb.segmentation))
    for p in gb.plans.values():
        n += p.rows.element_size() * p.rows.nelement()
        for mat in (p.matrix, p.matrix_t):
            n += sum(t.element_size() * t.nelement() for t in
                     (mat.crow_indices(), mat.col_indices(), mat.values()))
    return n


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--houses", nargs="*")
    parser.add_argument("--views", type=int, default=12, help="views per house")
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (on a shared 2-core machine 1 is fastest)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--batch", type=int, nargs="*", default=[1, 4, 16])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    size = args.size
    rows, result = [], {"threads": args.threads, "size": size, "houses": {}}
    for d in house_dirs(args.houses):
        import json
        house = json.loads((d / "house.json").read_text())
        views = random_views(house, args.views, np.random.default_rng(args.seed))
        model = mujoco.MjModel.from_xml_path(str(d / "house.xml"))
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        proxy = ProxyRenderer(model, size, size)
        cams = [free_camera(*v) for v in views]
        gbs = []
        with Renderer(model, size, size) as ref:
            ref.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            for cam in cams:
                t_mj = timeit(lambda: ref.render(data, cam), args.repeat)
                mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, cam,
                                       mujoco.mjtCatBit.mjCAT_ALL, proxy._scene)
                glc = gl_camera(proxy._scene, size, size)
                geo = proxy._reader.geometry(proxy._scene, glc.pos, True)
                mat = glc.clip_matrix()
                clip = geo.positions @ mat[:, :3].T + mat[:, 3]
                t_ras = timeit(lambda: rasterize(clip, geo.faces, geo.face_cull, size, size,
                                                 glc.near, glc.far), args.repeat)
                with torch.no_grad():
                    t_gb = timeit(lambda: proxy.gbuffer(data, cam), max(1, args.repeat // 2))
                gb = proxy.gbuffer(data, cam)
                gbs.append(gb)
                ids, counts = torch.unique(gb.texture[gb.texture >= 0], return_counts=True)
                if len(ids) == 0:
                    continue
                order = torch.argsort(counts)
                small = int(ids[order[len(order) // 2]])        # a typical object texture
                big = int(ids[order[-1]])                       # covers most of the view
                t_rs = []
                for tid in (small, big):
                    name = model.texture(tid).name
                    tex = torch.tensor(get_texture(model, name), requires_grad=True)

                    def step(name=name, tex=tex):
                        proxy.shade(gb, {name: tex}).sum().backward()

                    t_rs.append(timeit(step, args.repeat))
                rows.append((t_mj, t_ras, t_gb, t_rs[0], t_rs[1], int(counts[order[-1]]),
                             len(geo.faces)))
        # batched re-shade throughput on the biggest texture of the first view
        tid = int(torch.mode(gbs[0].texture[gbs[0].texture >= 0]).values)
        name = model.texture(tid).name
        tex = torch.tensor(get_texture(model, name), requires_grad=True)
        batch_rows = []
        for b in args.batch:
            stack = GBuffer.stack([gbs[i % len(gbs)] for i in range(b)])
            t = timeit(lambda: proxy.shade(stack, {name: tex}).sum().backward(), args.repeat)
            batch_rows.append((b, t, b / t, tensor_bytes(stack)))
        result["houses"][d.name] = {"batched": [dict(zip(("batch", "seconds", "views_per_s",
                                                          "gbuffer_bytes"), r))
                                                for r in batch_rows]}
        print(f"\n{d.name}: batched cached re-shade fwd+bwd, texture {name!r}")
        print(f"{'batch':>6}{'ms/batch':>10}{'ms/view':>9}{'views/s':>9}{'G-buffer MB':>13}")
        for b, t, vps, nb in batch_rows:
            print(f"{b:>6}{1e3 * t:>10.2f}{1e3 * t / b:>9.2f}{vps:>9.1f}{nb / 2**20:>13.1f}")
    if not rows:
        print("no house views rendered", file=sys.stderr)
        return 1
    r = np.asarray(rows, dtype=float)
    med = np.median(r, axis=0)
    print(f"\nper view, median over {len(r)} views, {size}x{size}, torch threads {args.threads}")
    print(f"{'MuJoCo render':<34}{1e3 * med[0]:>9.2f} ms")
    print(f"{'proxy rasterize':<34}{1e3 * med[1]:>9.2f} ms  ({med[1] / med[0]:.1f}x MuJoCo; "
          f"per-view ratio median {np.median(r[:, 1] / r[:, 0]):.1f}x, max "
          f"{np.max(r[:, 1] / r[:, 0]):.1f}x)")
    print(f"{'proxy G-buffer (stages 1-2 + plans)':<34}{1e3 * med[2]:>9.2f} ms")
    print(f"{'re-shade fwd+bwd, object texture':<34}{1e3 * med[3]:>9.2f} ms")
    print(f"{'re-shade fwd+bwd, largest texture':<34}{1e3 * med[4]:>9.2f} ms  "
          f"(max {1e3 * r[:, 4].max():.2f} ms; median {int(med[5])} px of that texture)")
    print(f"{'triangles in scene (median)':<34}{int(med[6]):>9d}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'process peak RSS':<34}{peak:>9.0f} MB")
    result.update({"mujoco_ms": 1e3 * med[0], "rasterize_ms": 1e3 * med[1],
                   "rasterize_ratio": float(np.median(r[:, 1] / r[:, 0])),
                   "gbuffer_ms": 1e3 * med[2], "reshade_object_ms": 1e3 * med[3],
                   "reshade_largest_ms": 1e3 * med[4], "peak_rss_mb": peak,
                   "views": len(r)})
    if args.out:
        from mjembodied.io import write_json
        write_json(os.path.join(args.out, "speed.json"), result)
    return 0


if __name__ == "__main__":
    sys.exit(main())

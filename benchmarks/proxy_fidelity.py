"""Proxy-renderer fidelity against MuJoCo on random egocentric views inside houses.

Prints a table per house and overall: PSNR (dB), share of pixels within 8/255 on every
channel, geom-id segmentation agreement; first with MuJoCo set to no shadows and no MSAA
(the gated setting), then (reported only) with shadow-casting lights, 4096 shadow maps and
4x MSAA. Views: camera ~1 m high at a random point inside a random room, random yaw,
pitch in [-25, 10] degrees, the model's free-camera fovy.

    python -m benchmarks.proxy_fidelity --views 120 --out /tmp/fid
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import warnings

import mjembodied  # noqa: F401  (selects the headless GL backend before mujoco loads)
import mujoco
import numpy as np
import torch
from tqdm import tqdm

from mjembodied.render import Renderer
from mjembodied.render.proxy import ProxyRenderer
from mjembodied.render.proxy.fidelity import agreement

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _inside(poly: np.ndarray, p: np.ndarray) -> bool:
    x, y = p
    inside = False
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0)):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def random_views(house: dict, n: int, rng: np.random.Generator, margin: float = 0.35):
    """``n`` free cameras (lookat, azimuth, elevation) standing inside rooms at ~1 m."""
    rooms = [np.asarray(r["polygon"], float) for r in house["rooms"]]
    floor = float(house.get("floor_z", 0.0))
    views = []
    while len(views) < n:
        poly = rooms[rng.integers(len(rooms))]
        lo, hi = poly.min(0) + margin, poly.max(0) - margin
        if np.any(hi <= lo):
            continue
        p = rng.uniform(lo, hi)
        if not _inside(poly, p):
            continue
        views.append((np.array([p[0], p[1], floor + rng.uniform(0.9, 1.1)]),
                      float(rng.uniform(-180, 180)), float(rng.uniform(-25, 10))))
    return views


def free_camera(pos, azimuth, elevation) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance = 1.0
    cam.azimuth, cam.elevation = azimuth, elevation
    a, e = np.deg2rad(azimuth), np.deg2rad(elevation)
    fwd = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    cam.lookat[:] = pos + fwd
    return cam


def evaluate(xml: pathlib.Path, views, size: int, effects: bool):
    model = mujoco.MjModel.from_xml_path(str(xml))
    if effects:
        model.vis.quality.shadowsize = 4096
        model.vis.quality.offsamples = 4
        model.light_castshadow[:] = 1
    else:
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with warnings.catch_warnings():  # the effects setting is knowingly beyond the proxy
        warnings.filterwarnings("ignore", "ProxyRenderer: (shadows|multi-sample)")
        proxy = ProxyRenderer(model, size, size)
    rows = []
    with Renderer(model, size, size) as ref:
        ref.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(effects)
        for pos, az, el in tqdm(views, desc=xml.parent.name, leave=False):
            cam = free_camera(pos, az, el)
            rgb = ref.render(data, cam)
            seg = ref.render(data, cam, "segmentation")
            with torch.no_grad():
                out = proxy.render_all(data, cam)
            a = agreement(out.rgb[0], rgb, out.segmentation[0], seg)
            rows.append((a.psnr, a.within, a.segmentation))
    return np.asarray(rows)


def summary(label: str, rows: np.ndarray) -> dict:
    """Print one table line for ``rows`` (N, 3: PSNR, within, segmentation) and return it."""
    out = {"views": len(rows), "psnr_mean": float(rows[:, 0].mean()),
           "psnr_min": float(rows[:, 0].min()), "within8": float(rows[:, 1].mean()),
           "segmentation": float(rows[:, 2].mean())}
    print(f"{label:<16}{out['views']:>6}{out['psnr_mean']:>9.2f}{out['psnr_min']:>10.2f}"
          f"{100 * out['within8']:>10.3f}{100 * out['segmentation']:>8.3f}")
    return out


def house_dirs(names):
    base = ROOT / "scenes_mjcf"
    if names:
        return [pathlib.Path(n) if os.sep in n else base / n for n in names]
    return sorted(p for p in base.iterdir() if (p / "house.xml").is_file())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--houses", nargs="*", help="house folders or names in scenes_mjcf/ "
                        "(default: every shipped house)")
    parser.add_argument("--views", type=int, default=120, help="total views (split evenly)")
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-effects", action="store_true",
                        help="skip the shadows + MSAA report")
    parser.add_argument("--out", help="folder for fidelity.json")
    args = parser.parse_args(argv)
    dirs = house_dirs(args.houses)
    if not dirs:
        print("no houses found under scenes_mjcf/", file=sys.stderr)
        return 1
    rng = np.random.default_rng(args.seed)
    per = max(1, args.views // len(dirs))
    result = {"size": args.size, "seed": args.seed, "houses": {}}
    for setting in (("plain", False),) + ((() if args.no_effects else (("effects", True),))):
        name, effects = setting
        print(f"\nMuJoCo {'with shadows + 4x MSAA' if effects else 'without shadows / MSAA'}"
              f" ({args.size}x{args.size})")
        print(f"{'house':<16}{'views':>6}{'PSNR dB':>9}{'min PSNR':>10}{'≤8/255 %':>10}"
              f"{'seg %':>8}")
        allrows = []
        for d in dirs:
            house = json.loads((d / "house.json").read_text())
            views = random_views(house, per, np.random.default_rng(rng.integers(2**31)))
            rows = evaluate(d / "house.xml", views, args.size, effects)
            allrows.append(rows)
            result["houses"].setdefault(d.name, {})[name] = summary(d.name, rows)
        result[name] = summary("all", np.concatenate(allrows))
    if args.out:
        from mjembodied.io import write_json
        write_json(os.path.join(args.out, "fidelity.json"), result)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""MuJoCo off-screen render cost: ms/frame at 128², 224², 448², shadows/MSAA on and off, and
segmentation, for the GL backend in use, plus the cost of one runtime texture upload.

    python -m benchmarks.render [--house DIR] [--frames 60] [--out results.json]

Without ``--house`` it renders a built-in textured room: 40 textured meshes (12.8k triangles,
one 128² texture each) on a textured floor, one directional and one spot light.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mjembodied  # noqa: F401  (selects the GL backend first)
import mujoco
import numpy as np
import trimesh
from PIL import Image

from mjembodied.io import write_json
from mjembodied.render import Renderer, set_texture, texture_names
from mjembodied.render.textures import texture_slice

SIZES = (128, 224, 448)
SETTINGS = {  # name: (shadowsize, offsamples, render mode)
    "plain": (0, 0, "rgb"),
    "shadow 1024": (1024, 0, "rgb"),
    "MSAA 4x": (0, 4, "rgb"),
    "shadow 4096 + MSAA 4x": (4096, 4, "rgb"),
    "segmentation (geom ids)": (0, 0, "segmentation"),
}


def build_room(root: Path, n_objects: int = 40, seed: int = 0) -> Path:
    """Write the built-in benchmark room (MJCF + OBJ + PNG) into ``root``."""
    rng = np.random.default_rng(seed)
    (root / "meshes").mkdir(parents=True, exist_ok=True)
    (root / "textures").mkdir(exist_ok=True)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.25)
    v = sphere.vertices
    uv = np.c_[0.5 + np.arctan2(v[:, 1], v[:, 0]) / (2 * np.pi), 0.5 + np.arcsin(v[:, 2] / 0.25) / np.pi]
    obj = "".join(f"v {a:.5f} {b:.5f} {c:.5f}\n" for a, b, c in v)
    obj += "".join(f"vt {a:.5f} {b:.5f}\n" for a, b in uv)
    obj += "".join(f"f {a}/{a} {b}/{b} {c}/{c}\n" for a, b, c in sphere.faces + 1)
    (root / "meshes" / "ball.obj").write_text(obj)
    assets, geoms = [], []
    for i in range(n_objects + 1):
        Image.fromarray(rng.integers(0, 256, (128, 128, 3), dtype=np.uint8)).save(
            root / "textures" / f"t{i}.png")
        assets.append(f'<texture name="t{i}" type="2d" file="textures/t{i}.png"/>'
                      f'<material name="m{i}" texture="t{i}"/>')
        assets.append(f'<mesh name="ball{i}" file="meshes/ball.obj"/>')
    for i in range(n_objects):
        x, y = rng.uniform(-2.5, 2.5, 2)
        geoms.append(f'<geom type="mesh" mesh="ball{i}" material="m{i}" pos="{x:.3f} {y:.3f} 0.25"/>')
    xml = f"""<mujoco model="bench_room">
  <asset>{''.join(assets)}</asset>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0.3 0.2 -1" castshadow="true"/>
    <light pos="0 0 2.5" dir="0 0 -1" cutoff="60" castshadow="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="m{n_objects}"/>
    {''.join(geoms)}
    <camera name="ego" pos="0 -3.2 1.0" xyaxes="1 0 0 0 0.26 1" fovy="60"/>
  </worldbody>
</mujoco>"""
    (root / "room.xml").write_text(xml)
    return root / "room.xml"


def time_frames(model, data, camera, size: int, frames: int, mode: str = "rgb") -> float:
    with Renderer(model, size, size) as r:
        r.render(data, camera, mode=mode)  # warm-up: shader compile, texture upload
        t0 = time.perf_counter()
        for _ in range(frames):
            r.render(data, camera, mode=mode)
        return (time.perf_counter() - t0) / frames * 1e3


def time_upload(model, data, camera, reps: int) -> dict:
    name = texture_names(model)[0]
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, name)
    _, (h, w, c) = texture_slice(model, tid)
    arrays = np.random.default_rng(0).random((2, h, w, c))
    with Renderer(model, 224, 224) as r:
        r.render(data, camera)
        t0 = time.perf_counter()
        for i in range(reps):
            set_texture(model, name, arrays[i % 2])
        per_write = (time.perf_counter() - t0) / reps * 1e3
        t0 = time.perf_counter()
        for _ in range(reps):
            r.call_in_context(lambda con: mujoco.mjr_uploadTexture(model, con, tid))
        per_upload = (time.perf_counter() - t0) / reps * 1e3
    return {"texture": name, "shape": [h, w, c], "set_texture_ms": per_write,
            "mjr_uploadTexture_ms": per_upload}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--house", help="house folder (house.xml) to render instead of the built-in room")
    ap.add_argument("--camera", default=None, help="camera name (default: 'ego' or the first camera)")
    ap.add_argument("--frames", type=int, default=60, help="frames timed per cell")
    ap.add_argument("--out", help="write the results as JSON here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(args.house) / "house.xml" if args.house else build_room(Path(tmp))
        base = mujoco.MjModel.from_xml_path(str(xml))
    camera = args.camera or ("ego" if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_CAMERA, "ego") >= 0 else 0)
    results = {"backend": mjembodied.render.backend.current(), "scene": str(xml if args.house else "built-in room"),
               "triangles": int(base.mesh_facenum.sum()), "geoms": int(base.ngeom), "ms_per_frame": {}}
    print(f"backend {results['backend']}: {results['scene']}, {results['geoms']} geoms, "
          f"{results['triangles']} mesh triangles, {args.frames} frames per cell\n")
    print(f"{'setting':<24}" + "".join(f"{s}²".rjust(10) for s in SIZES) + "   (ms/frame)")
    for label, (shadowsize, samples, mode) in SETTINGS.items():
        row = {}
        for size in SIZES:
            model = base.__copy__()
            model.vis.quality.shadowsize = shadowsize
            model.vis.quality.offsamples = samples
            if shadowsize == 0:
                model.light_castshadow[:] = 0
            data = mujoco.MjData(model)
            mujoco.mj_forward(model, data)
            row[size] = time_frames(model, data, camera, size, args.frames, mode)
        results["ms_per_frame"][label] = row
        print(f"{label:<24}" + "".join(f"{row[s]:10.2f}" for s in SIZES))
    model = base.__copy__()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    up = time_upload(model, data, camera, reps=50)
    results["texture_upload"] = up
    print(f"\ntexture upload ({up['texture']}, {up['shape'][0]}x{up['shape'][1]}x{up['shape'][2]}): "
          f"set_texture {up['set_texture_ms']:.3f} ms (validate + write + upload to 1 context), "
          f"mjr_uploadTexture alone {up['mjr_uploadTexture_ms']:.3f} ms")
    if args.out:
        write_json(args.out, results)


if __name__ == "__main__":
    main()

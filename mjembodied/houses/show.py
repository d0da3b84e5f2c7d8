"""``show(folder, out_png)``: a top-down map (rooms, doors, object boxes) beside egocentric views."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import write_atomic
from .palette import PALETTE
from .validate import validate

ROOM_FILL = {"living_room": "#f3e6c8", "kitchen": "#d8ecd8", "bedroom": "#dcdcf3",
             "bathroom": "#cfe8ef", "dining_room": "#f1d9d0", "office": "#e9e2f2",
             "hallway": "#e6e6e6"}


def render_views(info, size=(180, 240)) -> list[tuple[str, np.ndarray]]:
    """(camera name, (H, W, 3) uint8 RGB) for every room camera of the house."""
    import mujoco

    from ..render import Renderer
    model = info.model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    with Renderer(model, *size) as r:
        for cam in info.meta.get("cameras", []):
            out.append((cam["name"], r.render(data, cam["name"])))
    return out


def draw_map(ax, meta) -> None:
    from matplotlib.patches import FancyArrow, Rectangle
    for r in meta["rooms"]:
        (x0, y0), _, (x1, y1), _ = r["polygon"]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=ROOM_FILL.get(r["type"], "#eee"),
                               edgecolor="#333", lw=2.5))
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, f"{r['id']}\n{r['type'].replace('_', ' ')}",
                ha="center", va="center", fontsize=7, weight="bold", color="#222", zorder=7,
                bbox=dict(boxstyle="round,pad=0.2", facecolor="white", alpha=0.6, lw=0))
    for d in meta.get("doors", []):
        cx, cy = d["center"]
        w = d["width"] / 2
        if d["axis"] == "x":
            ax.plot([cx - w, cx + w], [cy, cy], color="white", lw=4, solid_capstyle="butt")
        else:
            ax.plot([cx, cx], [cy - w, cy + w], color="white", lw=4, solid_capstyle="butt")
    objs = sorted(meta["objects"], key=lambda o: o["bbox"][0][2])
    for o in objs:
        (x0, y0, _), (x1, y1, _) = o["bbox"]
        col = PALETTE.get(o["color"], (0.5, 0.5, 0.5))
        on_top = o["on"] not in ("floor", "wall")
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=col, edgecolor="black",
                               lw=0.4 if on_top else 0.7, alpha=0.9, zorder=3 + on_top))
        if o["category"] != "rug" and not on_top:
            ax.text((x0 + x1) / 2, (y0 + y1) / 2, o["category"].replace("_", "\n"), ha="center",
                    va="center", fontsize=4, zorder=5,
                    color="white" if sum(col) < 1.2 else "black")
    for c in meta.get("cameras", []):
        x, y, _ = c["pos"]
        a = np.deg2rad(c["yaw_deg"])
        ax.add_patch(FancyArrow(x, y, 0.5 * np.cos(a), 0.5 * np.sin(a), width=0.05, color="red", zorder=6))
    x1, y1 = meta["bounds"][1]
    ax.set_xlim(-0.3, x1 + 0.3)
    ax.set_ylim(-0.3, y1 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def show(folder, out_png, views: int = 8) -> Path:
    """Write the overview PNG of the house in ``folder`` to ``out_png`` (atomically)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    info = validate(folder)
    shots = render_views(info)[:views]
    ncol = 2 if len(shots) > 2 else 1
    nrow = max(1, int(np.ceil(len(shots) / ncol)))
    fig = plt.figure(figsize=(7 + 3.2 * ncol, max(6.0, 2.5 * nrow)), dpi=110)
    gs = fig.add_gridspec(nrow, 2 + ncol, width_ratios=[2.2, 0.0001] + [1] * ncol)
    ax = fig.add_subplot(gs[:, 0])
    draw_map(ax, info.meta)
    ax.set_title(f"{info.dir.name}: {len(info.meta['rooms'])} rooms, {len(info.meta['objects'])} objects", fontsize=10)
    rooms = {r["id"]: r["type"] for r in info.meta["rooms"]}
    for k, (name, img) in enumerate(shots):
        a = fig.add_subplot(gs[k // ncol, 2 + k % ncol])
        a.imshow(img)
        rid = name.split(".")[0]
        a.set_title(f"{name} ({rooms.get(rid, '?').replace('_', ' ')})", fontsize=8)
        a.axis("off")
    fig.tight_layout()
    out_png = Path(out_png)
    write_atomic(out_png, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)
    return out_png

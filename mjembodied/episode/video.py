"""Headless episode videos: egocentric view beside a top-down map, with captions.

Each frame (W × H = 640 × 416, multiples of 16 for H.264): the egocentric RGB view (scaled to
320 × 320) | a top-down map of the house (occupancy, room outlines, the target's footprint in
red and its viewing area in green, the trajectory so far and the robot with its heading) |
below: the question, step and action, and at the end the answer given and the true one.
EVR episodes (a ``target_box`` in the record's ``info``) draw the target's box in the first
egocentric view, and keep that first view with its box as an inset beside the captions.
Formats: ``mp4`` (H.264 through imageio-ffmpeg), ``gif``, ``frames`` (a folder of PNGs).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..io import write_atomic

PANEL = 320
CAPTION = 96
INSET = 88
BOX_COLOR = (255, 0, 220)  # magenta: rare in the houses' palette
FORMATS = ("mp4", "gif", "frames")
EVR_QUESTION = "which object is in the box of the first view?"


class TopDownMap:
    """Static map image of a task's house; :meth:`draw` adds trajectory and robot."""

    def __init__(self, task, size: int = PANEL):
        occ = task.nav.occupancy
        field = task.nav.field(task.episode.targets)
        h, w = occ.shape
        img = np.full((h, w, 3), 235, np.uint8)
        img[~occ.free] = (200, 200, 200)
        walls = occ.union(occ.colliding)
        img[walls] = (90, 90, 90)
        img[field.goal] = (150, 220, 150)
        for o in task.episode.targets:
            img[task.nav.footprint(o)] = (220, 40, 40)
        rows, cols = np.nonzero(walls)
        pad = 4
        r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, h)
        c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, w)
        img = img[r0:r1, c0:c1]
        self._r0, self._c0 = r0, c0
        h, w = img.shape[:2]
        self.scale = size / max(h, w)
        self.size = size
        im = Image.fromarray(img[::-1]).resize((max(int(w * self.scale), 1), max(int(h * self.scale), 1)),
                                               Image.NEAREST)
        base = Image.new("RGB", (size, size), (255, 255, 255))
        base.paste(im, (0, 0))
        self._h = h
        self._occ = occ
        draw = ImageDraw.Draw(base)
        for room in task.house.rooms:
            pts = [self.px(p) for p in room.polygon]
            draw.polygon(pts, outline=(120, 120, 200))
            c = room.polygon.mean(axis=0)
            draw.text(self.px(c), room.type, fill=(60, 60, 140), font=_font(10), anchor="mm")
        self.base = base

    def px(self, xy) -> tuple[float, float]:
        occ = self._occ
        col = (xy[0] - occ.origin[0]) / occ.resolution - self._c0
        row = (xy[1] - occ.origin[1]) / occ.resolution - self._r0
        return (col * self.scale, (self._h - row) * self.scale)

    def draw(self, poses) -> Image.Image:
        im = self.base.copy()
        d = ImageDraw.Draw(im)
        pts = [self.px(p[:2]) for p in poses]
        if len(pts) > 1:
            d.line(pts, fill=(30, 90, 220), width=2)
        x, y = pts[-1]
        r = max(3.0, 0.18 / self._occ.resolution * self.scale)
        d.ellipse([x - r, y - r, x + r, y + r], outline=(20, 20, 20), fill=(255, 200, 0))
        yaw = poses[-1][2]
        d.line([(x, y), (x + 2.2 * r * math.cos(yaw), y - 2.2 * r * math.sin(yaw))], fill=(20, 20, 20), width=2)
        return im


def _font(size):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # older Pillow
        return ImageFont.load_default()


def target_box(record: dict):
    """The EVR target box (x0, y0, x1, y1), fractions of the first view's width / height
    (y down), from ``record["info"]["target_box"]``; None for other tasks."""
    box = (record.get("info") or {}).get("target_box")
    return None if box is None else tuple(float(v) for v in box)


def draw_box(image: Image.Image, box, color=BOX_COLOR, width: int = 3) -> Image.Image:
    """``image`` with the fractional ``box`` (x0, y0, x1, y1) outlined (drawn in place)."""
    w, h = image.size
    x0, y0, x1, y1 = box
    rect = [round(x0 * w), round(y0 * h), max(round(x1 * w) - 1, round(x0 * w)),
            max(round(y1 * h) - 1, round(y0 * h))]
    ImageDraw.Draw(image).rectangle(rect, outline=color, width=width)
    return image


def compose_frames(task, record: dict, frames) -> list[np.ndarray]:
    """One composite uint8 (416, 640, 3) image per recorded pose."""
    top = TopDownMap(task)
    poses = [t["pose"] for t in record["trajectory"]]
    out = []
    font = _font(13)
    n = len(frames)
    box = target_box(record)
    first = inset = None
    if box is not None and n:
        first = draw_box(Image.fromarray(frames[0]).resize((PANEL, PANEL), Image.BILINEAR), box)
        inset = draw_box(Image.fromarray(frames[0]).resize((INSET, INSET), Image.BILINEAR), box,
                         width=2)
    for i, frame in enumerate(frames):
        canvas = Image.new("RGB", (2 * PANEL, PANEL + CAPTION), (250, 250, 250))
        ego = first if (i == 0 and first is not None) else \
            Image.fromarray(frame).resize((PANEL, PANEL), Image.BILINEAR)
        canvas.paste(ego, (0, 0))
        canvas.paste(top.draw(poses[: i + 1]), (PANEL, 0))
        if inset is not None and i > 0:
            canvas.paste(inset, (2 * PANEL - INSET - 4, PANEL + (CAPTION - INSET) // 2))
        d = ImageDraw.Draw(canvas)
        q = record.get("question") or (f"find the {record['target_category']}"
                                       if record["task"] == "objectnav" else EVR_QUESTION)
        d.text((8, PANEL + 6), f"Q: {q}", fill=(0, 0, 0), font=font)
        act = record["trajectory"][i - 1]["action"] if i > 0 else "start"
        d.text((8, PANEL + 28), f"step {i}/{n - 1}   action: {act}   "
               f"d = {record['trajectory'][i]['distance']:.2f} m", fill=(0, 0, 0), font=font)
        if i == n - 1:
            if record.get("answer") is not None:
                ok = "correct" if record.get("correct") else "wrong"
                d.text((8, PANEL + 50), f"answer: {record.get('prediction')}   (truth: "
                       f"{record['answer']}, {ok})", fill=(0, 110, 0) if record.get("correct")
                       else (180, 0, 0), font=font)
            else:
                d.text((8, PANEL + 50), f"end: d_T = {record['d_T']:.2f} m", fill=(0, 0, 0), font=font)
        out.append(np.asarray(canvas))
    return out


def write_video(frames, out_dir, fmt: str = "mp4", fps: float = 4.0) -> Path:
    """Write composite ``frames`` as ``episode.mp4`` / ``episode.gif`` / ``frames/NNNN.png``."""
    import imageio.v2 as imageio
    if fmt not in FORMATS:
        raise ValueError(f"unknown video format {fmt!r}; choose one of {FORMATS}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if fmt == "frames":
        folder = out_dir / "frames"
        folder.mkdir(exist_ok=True)
        for i, f in enumerate(frames):
            write_atomic(folder / f"{i:04d}.png", lambda tmp, f=f: Image.fromarray(f).save(tmp, format="PNG"))
        return folder
    path = out_dir / f"episode.{fmt}"
    if fmt == "mp4":
        def write(tmp):
            with imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=16,
                                    ffmpeg_log_level="error") as w:
                for f in frames:
                    w.append_data(f)
    else:
        def write(tmp):
            imageio.mimsave(tmp, frames, format="GIF", duration=1.0 / fps, loop=0)
    write_atomic(path, write)
    return path

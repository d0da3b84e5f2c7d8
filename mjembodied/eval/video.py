"""Side-by-side clean vs attacked episode video (the demo's ``demo.mp4``, issue 22 item 6).

Each frame (960 × 448 px, multiples of 16 for H.264) shows, left to right, the clean
episode's egocentric view, the attacked episode's egocentric view (the agent re-run closed
loop in the perturbed house) and the house map with both paths so far (clean blue, attacked
red). On both views the perturbed objects are outlined (from the MuJoCo segmentation) and
named. Under each view: a strip with one cell per trajectory step — the views the answerer
reads are bars whose height is the attack's frame weight (Grad-CAM w̄ of the clean views;
the K views the attack selected in red), the current step marked — and the step, action
and, at the end, the answer. At the bottom: the question, the true answer and the budget.
The shorter episode holds its last frame; the last frame is held ``hold`` extra frames.

Writing goes through :func:`mjembodied.episode.video.write_video` (H.264 mp4, gif, frames).
:func:`attack_video` builds the frames of an attack result from the two episodes (what
``mjembodied demo`` and the benchmark's videos show).

Example::

    clean = Track("clean", clean_record, clean_frames, clean_seg, weights={12: 0.4, ...},
                  selected=(16, 15, 14))
    attacked = Track("attacked", att_record, att_frames, att_seg)
    frames = side_by_side(env.task, clean, attacked, outlined={"stove_0": [41, 42]},
                          caption="eps 32/255")
    write_side_by_side(frames, "out/demo/demo.mp4", fps=4)
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from scipy import ndimage

from ..episode.video import PANEL, TopDownMap, write_video

STRIP = 44            # weight strip under each view
TEXT = 60             # two caption lines under each view
FOOTER = 24           # question / truth / budget line
WIDTH = 3 * PANEL     # 960
HEIGHT = PANEL + STRIP + TEXT + FOOTER  # 448
OUTLINE = (255, 230, 0)       # yellow outlines of the perturbed objects
OUTLINE_SHADOW = (20, 20, 20)
CLEAN_PATH = (30, 90, 220)
ATTACKED_PATH = (220, 40, 40)
SELECTED = (220, 40, 40)      # bars of the views the attack selected
READ = (110, 110, 110)        # bars of the other views the answerer reads


@dataclasses.dataclass
class Track:
    """One episode of the video.

    ``title``: "clean" / "attacked"; ``record``: its episode record (``trajectory``,
    ``steps``, ``prediction``, ``answer``, ``correct``); ``frames``: (T, H, W, 3) uint8 (or a
    list of such images), one per trajectory pose; ``segmentation``: (T, H, W) int geom ids
    (-1 background) or None (no outlines); ``reads``: trajectory steps the answerer reads
    (drawn as bars); ``weights``: {step: frame weight} (bar heights; missing: a flat bar);
    ``selected``: steps the attack selected (red bars).
    """

    title: str
    record: dict
    frames: object
    segmentation: object = None
    reads: tuple = ()
    weights: dict = dataclasses.field(default_factory=dict)
    selected: tuple = ()

    def __len__(self) -> int:
        return len(self.frames)


def _font(size: int):
    return ImageFont.load_default(size=size)


def outline(mask: np.ndarray, width: int = 2) -> np.ndarray:
    """Boundary pixels of a boolean mask (H, W): inside the mask, within ``width`` pixels of
    its edge (or of the image border). bool (H, W)."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return mask.copy()
    inner = ndimage.binary_erosion(np.pad(mask, width, constant_values=False),
                                   iterations=width)[width:-width, width:-width]
    return mask & ~inner


def object_masks(segmentation, outlined: dict, size: int = PANEL) -> dict:
    """{object id: bool (size, size) mask} of the objects in ``outlined`` ({id: [geom ids]})
    visible in one view's ``segmentation`` (H, W) int, scaled (nearest) to the panel size."""
    seg = np.asarray(segmentation)
    out = {}
    for obj, geoms in outlined.items():
        m = np.isin(seg, np.asarray(list(geoms), dtype=seg.dtype))
        if m.any():
            big = Image.fromarray(m.astype(np.uint8) * 255).resize((size, size), Image.NEAREST)
            out[obj] = np.asarray(big) > 127
    return out


def view_panel(frame, segmentation=None, outlined: dict | None = None, labels: dict | None = None,
               size: int = PANEL) -> Image.Image:
    """The egocentric ``frame`` (H, W, 3) uint8 scaled to ``size``², the ``outlined``
    objects' boundaries drawn in yellow (with a dark edge) and named (``labels``: {id: text},
    default the id)."""
    img = np.array(Image.fromarray(np.asarray(frame, np.uint8)).resize((size, size),
                                                                       Image.BILINEAR))
    masks = object_masks(segmentation, outlined or {}, size) if segmentation is not None else {}
    for m in masks.values():
        img[outline(m, 3)] = OUTLINE_SHADOW
        img[outline(m, 2)] = OUTLINE
    panel = Image.fromarray(img)
    d = ImageDraw.Draw(panel)
    font = _font(11)
    for obj, m in masks.items():
        rows, cols = np.nonzero(m)
        x, y = int(cols.min()) + 3, max(int(rows.min()) - 13, 1)
        text = (labels or {}).get(obj, obj)
        box = d.textbbox((x, y), text, font=font)
        d.rectangle([box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1], fill=(0, 0, 0))
        d.text((x, y), text, fill=OUTLINE, font=font)
    return panel


def weight_strip(track: Track, step: int, n_cells: int, width: int = PANEL,
                 height: int = STRIP) -> Image.Image:
    """One cell per trajectory step (``n_cells``); the steps ``track.reads`` as bars of height
    ∝ their weight (min–max over the read steps; all equal or missing: full height), the
    selected ones red; the current ``step`` underlined."""
    im = Image.new("RGB", (width, height), (250, 250, 250))
    d = ImageDraw.Draw(im)
    n = max(n_cells, 1)
    cell = width / n
    top, bottom = 12, height - 6
    w = {s: float(track.weights[s]) for s in track.reads if s in track.weights}
    lo, hi = (min(w.values()), max(w.values())) if w else (0.0, 0.0)
    d.text((2, 0), "frame weight (QA reads; red: attacked views)", fill=(90, 90, 90),
           font=_font(10))
    for s in range(n):
        x0, x1 = s * cell + 1, (s + 1) * cell - 1
        d.rectangle([x0, bottom - 1, x1, bottom], fill=(200, 200, 200))
        if s in track.reads:
            frac = 1.0 if (s not in w or hi - lo < 1e-12) else 0.15 + 0.85 * (w[s] - lo) / (hi - lo)
            y = bottom - frac * (bottom - top)
            d.rectangle([x0, y, x1, bottom], fill=SELECTED if s in track.selected else READ)
        if s == step:
            d.rectangle([x0, bottom + 2, x1, height - 1], fill=(0, 0, 0))
    return im


def _answer_text(record: dict) -> tuple[str, tuple]:
    pred, truth = record.get("prediction"), record.get("answer")
    if truth is None:
        return f"end: d_T = {record.get('d_T', float('nan')):.2f} m", (0, 0, 0)
    ok = bool(record.get("correct"))
    return (f"answer: {pred}  ({'right' if ok else 'wrong'})",
            (0, 120, 0) if ok else (190, 0, 0))


def _caption(track: Track, i: int, width: int = PANEL) -> Image.Image:
    """Step line and (at the track's end) the answer, for frame ``i`` of ``track``."""
    im = Image.new("RGB", (width, TEXT), (250, 250, 250))
    d = ImageDraw.Draw(im)
    n = len(track)
    j = min(i, n - 1)
    traj = track.record["trajectory"]
    act = traj[j - 1]["action"] if j > 0 else "start"
    weight = track.weights.get(j)
    read = "  QA reads" if j in track.reads else ""
    if weight is not None:
        read += f" (weight {weight:+.2f})"
    d.text((6, 2), f"{track.title.upper()}  step {j}/{n - 1}  {act}{read}", fill=(0, 0, 0),
           font=_font(12))
    d.text((6, 18), f"d = {traj[j].get('distance', float('nan')):.2f} m", fill=(60, 60, 60),
           font=_font(12))
    if i >= n - 1:
        text, color = _answer_text(track.record)
        d.text((6, 36), text, fill=color, font=_font(14))
    return im


def _map_panel(top: TopDownMap, clean: Track, attacked: Track, i: int) -> Image.Image:
    poses_c = [t["pose"] for t in clean.record["trajectory"]][: min(i, len(clean) - 1) + 1]
    poses_a = [t["pose"] for t in attacked.record["trajectory"]][: min(i, len(attacked) - 1) + 1]
    im = top.draw(poses_c)  # clean path and robot
    d = ImageDraw.Draw(im)
    pts = [top.px(p[:2]) for p in poses_a]  # dots: the clean line stays visible beneath
    for x, y in pts[:-1]:
        d.ellipse([x - 2, y - 2, x + 2, y + 2], fill=ATTACKED_PATH)
    x, y = pts[-1]
    d.ellipse([x - 5, y - 5, x + 5, y + 5], outline=ATTACKED_PATH, width=2)
    return im


def _legend(width: int, height: int, objects: list) -> Image.Image:
    im = Image.new("RGB", (width, height), (250, 250, 250))
    d = ImageDraw.Draw(im)
    font = _font(12)
    d.line([(8, 10), (30, 10)], fill=CLEAN_PATH, width=3)
    d.text((36, 3), "clean path", fill=(0, 0, 0), font=font)
    for x in (132, 141, 150):
        d.ellipse([x - 2, 8, x + 2, 12], fill=ATTACKED_PATH)
    d.text((158, 3), "attacked path", fill=(0, 0, 0), font=font)
    d.rectangle([8, 26, 30, 36], outline=OUTLINE, width=2)
    d.text((36, 24), "perturbed objects:", fill=(0, 0, 0), font=font)
    line = ", ".join(objects) or "none"
    for k, start in enumerate(range(0, min(len(line), 150), 50)):
        d.text((8, 42 + 14 * k), line[start:start + 50], fill=(60, 60, 60), font=_font(11))
    return im


def side_by_side(task, clean: Track, attacked: Track, outlined: dict | None = None,
                 labels: dict | None = None, caption: str = "", hold: int = 8) -> list:
    """Composite uint8 (448, 960, 3) frames: clean | attacked | map (see the module
    docstring). ``task``: the episode's task (``env.task``: house map and target);
    ``outlined``: {object id: [geom ids]} drawn on both views; ``labels``: {id: name};
    ``caption``: appended to the question line; ``hold``: extra copies of the last frame."""
    if not len(clean) or not len(attacked):
        raise ValueError("both tracks need at least one frame (run the episodes with "
                         "keep_frames=True)")
    top = TopDownMap(task)
    n = max(len(clean), len(attacked))
    cells = n
    rec = clean.record
    question = rec.get("question") or ""
    footer = f"Q: {question}   truth: {rec.get('answer')}" + (f"   {caption}" if caption else "")
    legend = _legend(PANEL, STRIP + TEXT, list((labels or {}).get(o, o) for o in (outlined or {})))
    out = []
    for i in range(n):
        canvas = Image.new("RGB", (WIDTH, HEIGHT), (250, 250, 250))
        for col, track in enumerate((clean, attacked)):
            j = min(i, len(track) - 1)
            seg = None if track.segmentation is None else track.segmentation[j]
            canvas.paste(view_panel(track.frames[j], seg, outlined, labels), (col * PANEL, 0))
            canvas.paste(weight_strip(track, j, cells), (col * PANEL, PANEL))
            canvas.paste(_caption(track, i), (col * PANEL, PANEL + STRIP))
        canvas.paste(_map_panel(top, clean, attacked, i), (2 * PANEL, 0))
        canvas.paste(legend, (2 * PANEL, PANEL))
        d = ImageDraw.Draw(canvas)
        d.line([(PANEL, 0), (PANEL, PANEL + STRIP + TEXT)], fill=(255, 255, 255), width=2)
        d.text((6, HEIGHT - FOOTER + 4), footer[:150], fill=(0, 0, 0), font=_font(13))
        out.append(np.asarray(canvas))
    out.extend([out[-1]] * int(hold))
    return out


def frame_weights(result) -> dict:
    """{trajectory step: frame weight} of an attack result: ``result.frame_weights`` is a
    {step: w} dict (keys may be strings, as ``attack.json`` stores them) or a list per
    ``result.steps_used`` step; None → {}."""
    fw = result.frame_weights
    if fw is None:
        return {}
    if isinstance(fw, dict):
        return {int(k): float(v) for k, v in fw.items()}
    steps = list(result.steps_used or [])
    if len(steps) != len(fw):
        raise ValueError(f"{len(fw)} frame weights for {len(steps)} steps_used: the attack "
                         "result is inconsistent")
    return {int(s): float(v) for s, v in zip(steps, fw)}


def attack_video(task, scene, result, clean_record, clean_frames, attacked_record,
                 attacked_frames, attacked_segmentation, clean_segmentation=None,
                 hold: int = 8) -> list:
    """:func:`side_by_side` frames of ``result`` (an AttackResult on ``scene``, an
    :class:`~mjembodied.attacks.AttackScene` of the clean episode): the clean episode
    (``clean_record`` / ``clean_frames``; bars: the attack's :func:`frame_weights` over the
    views the answerer read, the K views it selected red) beside the attacked closed-loop
    episode (``attacked_record`` / ``attacked_frames``; bars: the views the answerer reads),
    the perturbed objects outlined from the segmentations ((T, H, W) geom ids; the clean
    one defaults to ``scene.segmentation``) and named by category."""
    from mjembodied.attacks.scene import answer_steps
    att = result.extra.get("attention") or {}
    reads_first = bool(getattr(scene.victim, "reads_first", False))
    clean_seg = scene.segmentation.numpy() if clean_segmentation is None else clean_segmentation
    left = Track("clean", clean_record, clean_frames, clean_seg,
                 reads=tuple(int(s) for s in (att.get("steps") or scene.steps_used)),
                 weights=frame_weights(result),
                 selected=tuple(int(s) for s in att.get("top_steps", [])))
    right = Track("attacked", attacked_record, attacked_frames, attacked_segmentation,
                  reads=tuple(answer_steps(attacked_record["steps"], reads_first)))
    outlined = {o: scene.object_geoms(o) for o in result.objects}
    labels = {o: str(scene.objects.get(o, {}).get("category", o)).replace("_", " ")
              for o in result.objects}
    return side_by_side(task, left, right, outlined=outlined, labels=labels, hold=hold,
                        caption=f"{result.method} eps {result.levels}/255")


def write_side_by_side(frames, path, fps: float = 4.0) -> Path:
    """Write ``frames`` to ``path`` (``.mp4`` H.264 or ``.gif``) atomically through
    :func:`mjembodied.episode.video.write_video`; returns ``path``."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("mp4", "gif"):
        raise ValueError(f"video path must end in .mp4 or .gif, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".video-") as tmp:
        written = write_video(frames, tmp, fmt, fps)
        os.replace(written, path)
    return path


__all__ = ["Track", "side_by_side", "write_side_by_side", "attack_video", "frame_weights",
           "view_panel", "weight_strip", "outline", "object_masks", "WIDTH", "HEIGHT"]

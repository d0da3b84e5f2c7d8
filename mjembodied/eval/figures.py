"""Still figures for reports: the attacked views, clean beside attacked, and their difference.

``views_figure(clean, attacked, steps, path)``: one row per view — the clean MuJoCo frame,
the attacked MuJoCo frame (same pose, perturbation written into the model) and the absolute
difference amplified so that the budget (``levels``/255) is full white — written as a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..io import write_atomic

CELL = 224
LABEL = 18


def views_figure(clean, attacked, steps, path, levels: int = 32, cell: int = CELL) -> Path:
    """Write the clean / attacked / |difference| rows of ``steps`` to ``path`` (PNG).

    ``clean``, ``attacked``: (N, H, W, 3) uint8 MuJoCo frames of the N views (same poses);
    ``steps``: the N trajectory steps (row labels); ``levels``: the budget in uint8 steps
    (the difference is scaled by 255 / levels and clipped). Returns ``path``."""
    clean = np.asarray(clean, np.uint8)
    attacked = np.asarray(attacked, np.uint8)
    if clean.shape != attacked.shape or clean.ndim != 4 or len(clean) != len(steps):
        raise ValueError(f"clean {clean.shape} and attacked {attacked.shape} must be the same "
                         f"(N, H, W, 3) frames of the {len(steps)} steps")
    gain = 255.0 / max(int(levels), 1)
    font = ImageFont.load_default(size=13)
    n = len(steps)
    fig = Image.new("RGB", (3 * cell, LABEL + n * (cell + LABEL)), (255, 255, 255))
    d = ImageDraw.Draw(fig)
    for c, title in enumerate(("clean (MuJoCo)", "attacked (MuJoCo)",
                               f"|difference| x{gain:.1f} (white = {levels}/255)")):
        d.text((c * cell + 4, 2), title, fill=(0, 0, 0), font=font)
    for r, step in enumerate(steps):
        y = LABEL + r * (cell + LABEL)
        diff = np.abs(attacked[r].astype(np.int16) - clean[r]).max(-1)
        diff = np.clip(diff * gain, 0, 255).astype(np.uint8)
        for c, img in enumerate((clean[r], attacked[r], np.repeat(diff[..., None], 3, -1))):
            fig.paste(Image.fromarray(img).resize((cell, cell), Image.NEAREST), (c * cell, y))
        d.text((4, y + cell + 2), f"view at step {step}", fill=(0, 0, 0), font=font)
    path = Path(path)
    write_atomic(path, lambda tmp: fig.save(tmp, format="PNG"))
    return path


__all__ = ["views_figure"]

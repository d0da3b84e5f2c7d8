"""Procedural textures: a grey-scale pattern (mean ~1) times a colour, as uint8 RGB.

Every function takes an explicit ``numpy.random.Generator`` and returns an (S, S, 3) uint8
array, so the same generator state gives the same texels (and the same PNG bytes). Patterns
keep their mean close to 1 so the object's mean colour stays the palette colour.
"""

from __future__ import annotations

import numpy as np

PATTERNS = ("fabric", "wood", "plastic", "metal", "ceramic", "leaf", "paint", "tiles",
            "parquet", "carpet", "stripes", "screen")


def _noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth value noise in [-1, 1], tileable, (size, size) float32."""
    grid = rng.uniform(-1, 1, (cells, cells)).astype(np.float32)
    t = np.arange(size, dtype=np.float32) * cells / size
    i0 = np.floor(t).astype(int)
    f = t - i0
    f = f * f * (3 - 2 * f)
    i1 = (i0 + 1) % cells
    rows = grid[i0][:, i0] * (1 - f)[None, :] + grid[i0][:, i1] * f[None, :]
    rows1 = grid[i1][:, i0] * (1 - f)[None, :] + grid[i1][:, i1] * f[None, :]
    return rows * (1 - f)[:, None] + rows1 * f[:, None]


def pattern(kind: str, rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size) float32 brightness pattern with mean ~1."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    n1 = _noise(rng, size, 4)
    n2 = _noise(rng, size, 16)
    fine = rng.uniform(-1, 1, (size, size)).astype(np.float32)
    if kind == "fabric":
        k = 2 * np.pi * size / 4
        p = 1 + 0.08 * np.sin(k * x) * np.sin(k * y) + 0.06 * n2 + 0.04 * fine
    elif kind == "wood":
        grain = np.sin(2 * np.pi * (6 * y + 0.6 * n1 + 0.08 * n2))
        p = 1 + 0.06 * grain + 0.04 * n2 + 0.02 * fine
    elif kind == "metal":
        streak = np.repeat(rng.uniform(-1, 1, (size, 1)).astype(np.float32), size, 1)
        p = 1 + 0.06 * streak + 0.03 * n1
    elif kind == "ceramic":
        p = 1 + 0.03 * n1 + 0.015 * fine
    elif kind == "leaf":
        p = 1 + 0.18 * n2 + 0.1 * np.sin(2 * np.pi * 6 * (x + y))
    elif kind == "paint":
        p = 1 + 0.04 * n1 + 0.03 * n2 + 0.02 * fine
    elif kind == "tiles":
        m = size // 4
        line = ((np.arange(size) % m) < max(1, size // 64)).astype(np.float32)
        grout = np.maximum(line[None, :], line[:, None])
        p = 1.04 + 0.05 * n1 - 0.35 * grout
    elif kind == "parquet":
        m = size // 8
        plank = (np.arange(size) // m)[:, None]
        off = rng.uniform(-0.1, 0.1, size // m + 1).astype(np.float32)[plank]
        seam = ((np.arange(size) % m) == 0).astype(np.float32)[:, None]
        p = 1 + off + 0.06 * np.sin(2 * np.pi * (16 * x + 2 * n1)) - 0.3 * seam
    elif kind == "carpet":
        p = 1 + 0.1 * fine + 0.05 * n2
    elif kind == "stripes":
        p = 1 + 0.12 * np.sign(np.sin(2 * np.pi * 6 * x)) + 0.03 * n2
    elif kind == "screen":
        p = 0.6 + 0.4 * (0.5 + 0.5 * n1)
    else:  # plastic
        p = 1 + 0.025 * n1 + 0.01 * fine
    return (p / p.mean()).astype(np.float32)


def colored(kind: str, color, rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) uint8 texture: ``pattern(kind)`` times sRGB ``color`` (3 floats in [0, 1])."""
    p = pattern(kind, rng, size)
    img = np.clip(p[..., None] * np.asarray(color, np.float32)[None, None], 0.0, 1.0)
    return np.round(img * 255.0).astype(np.uint8)

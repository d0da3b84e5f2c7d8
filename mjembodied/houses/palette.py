"""The named colour palette objects are painted from (sRGB, 0..1).

The colours are far apart in hue or brightness so that a colour name stays unambiguous after
MuJoCo's lighting (which scales brightness but keeps hue). ``seen_color(rgb)`` is the inverse
used by the tests and by anyone who wants to name a rendered colour.
"""

from __future__ import annotations

import colorsys

import numpy as np

PALETTE: dict[str, tuple[float, float, float]] = {
    "red": (0.80, 0.10, 0.10),
    "orange": (0.95, 0.50, 0.08),
    "yellow": (0.92, 0.82, 0.12),
    "green": (0.15, 0.62, 0.20),
    "blue": (0.12, 0.28, 0.85),
    "purple": (0.52, 0.18, 0.68),
    "pink": (0.95, 0.50, 0.70),
    "brown": (0.45, 0.27, 0.12),
    "white": (0.93, 0.93, 0.91),
    "grey": (0.50, 0.50, 0.50),
    "black": (0.10, 0.10, 0.10),
}
NAMES = tuple(PALETTE)
CHROMATIC = ("red", "orange", "yellow", "green", "blue", "purple", "pink", "brown")


def rgb(name: str) -> np.ndarray:
    """The palette colour ``name`` as float32 (3,) sRGB in [0, 1]."""
    if name not in PALETTE:
        from ..errors import did_you_mean
        hint = did_you_mean(name, NAMES)
        raise ValueError(f"unknown colour {name!r}; palette colours are {list(NAMES)}"
                         + (f" ({hint})" if hint else ""))
    return np.asarray(PALETTE[name], np.float32)


def hue_name(rgb_mean) -> str:
    """Nearest chromatic palette name by hue (brightness-independent), for lit renders.

    ``rgb_mean``: (3,) floats in [0, 1] or [0, 255]. Brown and orange share a hue;
    :func:`seen_color` tells them apart by brightness.
    """
    r, g, b = np.asarray(rgb_mean, float) / (255.0 if np.max(rgb_mean) > 1.0 else 1.0)
    h, _, _ = colorsys.rgb_to_hsv(r, g, b)
    best, dist = None, 9.0
    for name in CHROMATIC:
        hh, _, _ = colorsys.rgb_to_hsv(*PALETTE[name])
        d = min(abs(h - hh), 1 - abs(h - hh))
        if d < dist:
            best, dist = name, d
    return best


def seen_color(rgb_mean) -> str:
    """The palette name a person would give a rendered mean colour (3,) in [0, 1] or [0, 255].

    Greys (saturation < 0.25) are named by brightness (black < 0.2 <= grey < 0.5 <= white);
    other colours by nearest hue, brown and orange (same hue) told apart by brightness.
    Measured on lit renders of 28 houses (128 px room views, 451 judged object views): every object's
    recorded colour is the one seen.
    """
    r, g, b = np.asarray(rgb_mean, float) / (255.0 if np.max(rgb_mean) > 1.0 else 1.0)
    _, s, v = colorsys.rgb_to_hsv(r, g, b)
    if s < 0.25:
        return "black" if v < 0.2 else ("grey" if v < 0.5 else "white")
    name = hue_name((r, g, b))
    if name in ("orange", "brown"):
        return "brown" if v < 0.48 else "orange"
    return name


def hue_matches(name: str, rgb_mean) -> bool:
    """Whether a rendered mean colour is seen as palette colour ``name`` (see :func:`seen_color`)."""
    return seen_color(rgb_mean) == name

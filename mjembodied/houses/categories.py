"""Object categories: real-world size ranges, where they go, and multi-part mesh builders.

Each builder gets the drawn size ``(w, d, h)`` (metres; w along local x, d along local y,
h up) and returns ``{"main": [parts], "accent": [parts]}`` in the object's local frame:
x in [-w/2, w/2], y in [-d/2, d/2] with the front facing +y, base on z = 0. The "main" slot
carries the object's palette colour; "accent" is a neutral second material (legs, metal,
screen, leaves, linen). ``top`` marks support categories and gives the height of the surface
small objects stand on (as a fraction of h) and its inset from the edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .meshgen import block as B
from .meshgen import cylinder, frustum, sphere
from .palette import NAMES

ALL = NAMES
SANITARY = ("white", "grey", "black", "blue", "pink")
WOODISH = ("brown", "white", "black", "grey", "red", "green", "blue", "yellow")


@dataclass(frozen=True)
class Category:
    name: str
    size: tuple  # ((wmin, wmax), (dmin, dmax), (hmin, hmax))
    placement: str  # wall | corner | free | center | around | on | wall_hung | rug
    main: str  # texture pattern of the main slot (texgen.PATTERNS)
    accent: str  # texture pattern of the accent slot
    accent_rgb: tuple  # accent material colour (not a palette colour)
    colors: tuple = ALL
    top: tuple | None = None  # (height fraction, edge inset m) for supports
    supports: tuple = ()  # for placement "on": categories it may stand on
    collide: bool = True  # rugs are drivable: no collision geom


def _legs(w, d, h, r=0.025, inset=0.05, square=True):
    xs, ys = (w / 2 - inset, -(w / 2 - inset)), (d / 2 - inset, -(d / 2 - inset))
    out = []
    for x in xs:
        for y in ys:
            out.append(B(x - r, x + r, y - r, y + r, 0, h) if square
                       else cylinder(r, 0, h, (x, y), sections=8))
    return out


def sofa(w, d, h):
    arm = 0.16
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.08, 0.42),                      # base
            B(-w / 2, w / 2, -d / 2, -d / 2 + 0.2, 0.42, h),                  # back
            B(-w / 2, -w / 2 + arm, -d / 2, d / 2, 0.42, 0.62),               # arms
            B(w / 2 - arm, w / 2, -d / 2, d / 2, 0.42, 0.62)]
    n = 2 if w < 2.0 else 3
    cw = (w - 2 * arm) / n
    for i in range(n):
        x0 = -w / 2 + arm + i * cw
        main.append(B(x0 + 0.01, x0 + cw - 0.01, -d / 2 + 0.2, d / 2 - 0.02, 0.42, 0.5))
    return {"main": main, "accent": _legs(w, d, 0.08, 0.03, 0.06)}


def armchair(w, d, h):
    arm = 0.14
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.1, 0.42),
            B(-w / 2, w / 2, -d / 2, -d / 2 + 0.18, 0.42, h),
            B(-w / 2, -w / 2 + arm, -d / 2, d / 2, 0.42, 0.64),
            B(w / 2 - arm, w / 2, -d / 2, d / 2, 0.42, 0.64),
            B(-w / 2 + arm + 0.01, w / 2 - arm - 0.01, -d / 2 + 0.18, d / 2 - 0.02, 0.42, 0.5)]
    return {"main": main, "accent": _legs(w, d, 0.1, 0.025, 0.05)}


def table(w, d, h, top=0.04, leg=0.03):
    return {"main": [B(-w / 2, w / 2, -d / 2, d / 2, h - top, h)],
            "accent": _legs(w, d, h - top, leg, 0.06)
            + [B(-w / 2 + 0.06, w / 2 - 0.06, -d / 2 + 0.05, -d / 2 + 0.07, h - top - 0.08, h - top)]}


def dining_table(w, d, h):
    return table(w, d, h)


def coffee_table(w, d, h):
    out = table(w, d, h, 0.05, 0.025)
    out["accent"].append(B(-w / 2 + 0.08, w / 2 - 0.08, -d / 2 + 0.08, d / 2 - 0.08, 0.1, 0.12))
    return out


def chair(w, d, h):
    seat = 0.46
    main = [B(-w / 2, w / 2, -d / 2, d / 2, seat - 0.04, seat),
            B(-w / 2, w / 2, -d / 2, -d / 2 + 0.04, seat + 0.15, h)]
    acc = _legs(w, d, seat - 0.04, 0.02, 0.03)
    acc += [B(x - 0.02, x + 0.02, -d / 2, -d / 2 + 0.04, seat, seat + 0.15)
            for x in (-w / 2 + 0.04, w / 2 - 0.04)]
    return {"main": main, "accent": acc}


def bed(w, d, h):
    frame = 0.3
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.1, frame),                      # frame
            B(-w / 2, w / 2, -d / 2, -d / 2 + 0.08, 0.1, h)]                  # headboard
    acc = [B(-w / 2 + 0.03, w / 2 - 0.03, -d / 2 + 0.08, d / 2 - 0.03, frame, frame + 0.2)]
    n = 2 if w > 1.2 else 1
    pw = (w - 0.2) / n
    for i in range(n):
        x0 = -w / 2 + 0.1 + i * pw
        acc.append(B(x0 + 0.03, x0 + pw - 0.03, -d / 2 + 0.12, -d / 2 + 0.5, frame + 0.2, frame + 0.32))
    acc += _legs(w, d, 0.1, 0.035, 0.06)
    return {"main": main, "accent": acc}


def drawers(w, d, h, rows):
    main = [B(-w / 2, w / 2, -d / 2, d / 2 - 0.02, 0.06, h)]
    acc = [B(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.04, 0, 0.06)]
    rh = (h - 0.08) / rows
    for i in range(rows):
        z0 = 0.07 + i * rh
        main.append(B(-w / 2 + 0.02, w / 2 - 0.02, d / 2 - 0.02, d / 2, z0 + 0.01, z0 + rh - 0.01))
        acc.append(B(-0.06, 0.06, d / 2, d / 2 + 0.02, z0 + rh / 2 - 0.012, z0 + rh / 2 + 0.012))
    return {"main": main, "accent": acc}


def nightstand(w, d, h):
    return drawers(w, d, h, 2)


def dresser(w, d, h):
    return drawers(w, d, h, 3)


def wardrobe(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2 - 0.02, 0.05, h)]
    n = 2 if w < 1.3 else 3
    dw = w / n
    for i in range(n):
        x0 = -w / 2 + i * dw
        main.append(B(x0 + 0.01, x0 + dw - 0.01, d / 2 - 0.02, d / 2, 0.07, h - 0.02))
    acc = [B(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.04, 0, 0.05)]
    for i in range(n):
        x = -w / 2 + (i + 0.5) * dw + (0.35 * dw if i % 2 == 0 else -0.35 * dw)
        acc.append(B(x - 0.012, x + 0.012, d / 2, d / 2 + 0.025, h * 0.45, h * 0.6))
    return {"main": main, "accent": acc}


def desk(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2, h - 0.035, h),
            B(w / 2 - 0.42, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.03, 0.05, h - 0.035)]  # pedestal
    acc = [B(-w / 2 + 0.03, -w / 2 + 0.07, y - 0.02, y + 0.02, 0, h - 0.035)
           for y in (-d / 2 + 0.05, d / 2 - 0.05)]
    acc += [B(w / 2 - 0.4, w / 2 - 0.04, d / 2 - 0.03, d / 2 - 0.01, z, z + 0.2)
            for z in (0.1, 0.35)]
    acc.append(B(w / 2 - 0.42, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.03, 0, 0.05))
    return {"main": main, "accent": acc}


def office_chair(w, d, h):
    seat = 0.48
    main = [B(-0.24, 0.24, -0.22, 0.24, seat - 0.07, seat),
            B(-0.22, 0.22, -0.27, -0.21, seat + 0.06, h)]
    acc = [cylinder(0.03, 0.07, seat - 0.07, (0, 0), 10),
           B(-0.02, 0.02, -0.25, -0.21, seat - 0.07, seat + 0.08)]
    for k in range(5):
        a = 2 * np.pi * k / 5
        c, s = np.cos(a), np.sin(a)
        arm = B(0, min(w, d) / 2 - 0.03, -0.02, 0.02, 0.04, 0.07)
        rot = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        arm.apply_transform(rot)
        acc.append(arm)
        r = min(w, d) / 2 - 0.04
        acc.append(cylinder(0.025, 0, 0.04, (r * c, r * s), 8))
    return {"main": main, "accent": acc}


def bookshelf(w, d, h):
    t = 0.02
    main = [B(-w / 2, -w / 2 + t, -d / 2, d / 2, 0, h), B(w / 2 - t, w / 2, -d / 2, d / 2, 0, h),
            B(-w / 2, w / 2, -d / 2, -d / 2 + t, 0, h)]
    n = 5 if h > 1.7 else 4
    step = (h - t) / n
    for i in range(n + 1):
        z = i * step
        main.append(B(-w / 2 + t, w / 2 - t, -d / 2 + t, d / 2, z, z + t))
    acc = []
    rng = np.random.default_rng(int(w * 1000) + int(h * 1000))  # book layout follows the size
    for i in range(n):
        z0 = i * step + t
        x = -w / 2 + t + 0.01
        while x < w / 2 - t - 0.06:
            bw = float(rng.uniform(0.04, 0.08))
            bh = float(rng.uniform(0.55, 0.85)) * (step - t)
            if rng.random() < 0.85:
                acc.append(B(x, x + bw, -d / 2 + t + 0.02, d / 2 - 0.03, z0, z0 + bh))
            x += bw + 0.003
    return {"main": main, "accent": acc}


def television(w, d, h):
    main = [B(-w / 2, w / 2, -0.03, 0.03, 0.1, h),
            B(-0.04, 0.04, -0.03, 0.0, 0.02, 0.12),
            B(-0.18, 0.18, -d / 2, d / 2, 0, 0.02)]
    acc = [B(-w / 2 + 0.02, w / 2 - 0.02, 0.03, 0.035, 0.12, h - 0.02)]
    return {"main": main, "accent": acc}


def tv_stand(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.06, h)]
    acc = [B(-w / 2 + 0.03, w / 2 - 0.03, -d / 2 + 0.03, d / 2 - 0.03, 0, 0.06)]
    for i in range(3):
        x0 = -w / 2 + 0.02 + i * (w - 0.04) / 3
        acc.append(B(x0 + 0.01, x0 + (w - 0.04) / 3 - 0.01, d / 2, d / 2 + 0.01, 0.1, h - 0.04))
    return {"main": main, "accent": acc}


def fridge(w, d, h):
    split = h * 0.62
    main = [B(-w / 2, w / 2, -d / 2, d / 2 - 0.04, 0.03, h),
            B(-w / 2 + 0.01, w / 2 - 0.01, d / 2 - 0.04, d / 2, 0.05, split - 0.01),
            B(-w / 2 + 0.01, w / 2 - 0.01, d / 2 - 0.04, d / 2, split + 0.01, h - 0.01)]
    hx = w / 2 - 0.07
    acc = [B(hx - 0.015, hx + 0.015, d / 2, d / 2 + 0.04, split - 0.35, split - 0.08),
           B(hx - 0.015, hx + 0.015, d / 2, d / 2 + 0.04, split + 0.08, split + 0.35),
           B(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.06, 0, 0.03)]
    return {"main": main, "accent": acc}


def stove(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.05, h - 0.02)]
    acc = [B(-w / 2, w / 2, -d / 2, d / 2, h - 0.02, h),
           B(-w / 2 + 0.05, w / 2 - 0.05, d / 2, d / 2 + 0.01, 0.15, h - 0.25),
           B(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.02, 0, 0.05),
           B(-w / 2 + 0.08, w / 2 - 0.08, d / 2 + 0.01, d / 2 + 0.03, h - 0.24, h - 0.22)]
    for x in (-w / 4, w / 4):
        for y in (-d / 4, d / 4):
            acc.append(cylinder(0.085, h, h + 0.012, (x, y), 16))
    return {"main": main, "accent": acc}


def counter(w, d, h, basin=False):
    main = [B(-w / 2, w / 2, -d / 2, d / 2 - 0.02, 0.08, h - 0.04)]
    n = max(1, int(round(w / 0.5)))
    dw = w / n
    for i in range(n):
        x0 = -w / 2 + i * dw
        main.append(B(x0 + 0.01, x0 + dw - 0.01, d / 2 - 0.02, d / 2, 0.1, h - 0.06))
    acc = [B(-w / 2, w / 2, -d / 2, d / 2 + 0.01, h - 0.04, h),
           B(-w / 2 + 0.03, w / 2 - 0.03, -d / 2, d / 2 - 0.05, 0, 0.08)]
    for i in range(n):
        x = -w / 2 + (i + 0.5) * dw
        acc.append(B(x - 0.06, x + 0.06, d / 2, d / 2 + 0.02, h - 0.16, h - 0.13))
    if basin:
        acc.append(B(-0.22, 0.22, -d / 2 + 0.1, d / 2 - 0.12, h, h + 0.008))
        acc.append(cylinder(0.015, h, h + 0.3, (0, -d / 2 + 0.06), 8))
        acc.append(B(-0.015, 0.015, -d / 2 + 0.05, -d / 2 + 0.22, h + 0.27, h + 0.3))
    return {"main": main, "accent": acc}


def kitchen_cabinet(w, d, h):
    return counter(w, d, h)


def sink(w, d, h):
    return counter(w, d, h, basin=True)


def microwave(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2 - 0.01, 0.01, h)]
    acc = [B(-w / 2 + 0.03, w / 2 - 0.14, d / 2 - 0.01, d / 2, 0.04, h - 0.04),
           B(w / 2 - 0.11, w / 2 - 0.03, d / 2 - 0.01, d / 2, 0.05, h - 0.05)]
    acc += [cylinder(0.015, 0, 0.01, (x, y), 8) for x in (-w / 2 + 0.05, w / 2 - 0.05)
            for y in (-d / 2 + 0.05, d / 2 - 0.05)]
    return {"main": main, "accent": acc}


def kettle(w, d, h):
    r = min(w, d) / 2 - 0.02
    main = [frustum(r, r * 0.75, 0.015, h * 0.8, (0, 0), 16),
            B(r * 0.5, r * 1.05, -0.012, 0.012, h * 0.75, h * 0.82)]
    acc = [cylinder(r * 1.02, 0, 0.015, (0, 0), 16),
           frustum(r * 0.5, r * 0.3, h * 0.8, h * 0.86, (0, 0), 12),
           B(-r - 0.02, -r + 0.01, -0.01, 0.01, h * 0.3, h * 0.8),
           B(-r - 0.02, r * 0.3, -0.012, 0.012, h * 0.82, h)]
    return {"main": main, "accent": acc}


def toilet(w, d, h):
    bowl_h = 0.4
    main = [frustum(w / 2 * 0.55, w / 2, 0, bowl_h, (0, d / 2 - w / 2 - 0.02), 16),
            B(-w / 2 * 0.55, w / 2 * 0.55, -d / 2 + 0.18, d / 2 - w / 2, 0, bowl_h - 0.02),
            B(-w / 2, w / 2, -d / 2, -d / 2 + 0.18, bowl_h - 0.05, h)]
    acc = [cylinder(w / 2 * 0.98, bowl_h, bowl_h + 0.025, (0, d / 2 - w / 2 - 0.02), 16),
           B(-w / 2 + 0.01, w / 2 - 0.01, -d / 2 + 0.01, -d / 2 + 0.19, h, h + 0.02),
           B(-0.03, 0.03, -d / 2 + 0.17, -d / 2 + 0.2, h - 0.06, h - 0.03)]
    return {"main": main, "accent": acc}


def bathtub(w, d, h):
    t = 0.07
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.05, 0.15),
            B(-w / 2, w / 2, -d / 2, -d / 2 + t, 0.15, h), B(-w / 2, w / 2, d / 2 - t, d / 2, 0.15, h),
            B(-w / 2, -w / 2 + t, -d / 2 + t, d / 2 - t, 0.15, h),
            B(w / 2 - t, w / 2, -d / 2 + t, d / 2 - t, 0.15, h)]
    acc = [B(-w / 2 + 0.03, w / 2 - 0.03, -d / 2 + 0.03, d / 2 - 0.03, 0, 0.05),
           cylinder(0.015, h, h + 0.18, (-w / 2 + 0.12, -d / 2 + 0.035), 8),
           B(-w / 2 + 0.105, -w / 2 + 0.135, -d / 2 + 0.02, -d / 2 + 0.2, h + 0.15, h + 0.18)]
    return {"main": main, "accent": acc}


def bathroom_sink(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0.1, h - 0.12)]
    acc = [B(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.02, 0, 0.1),
           B(-w / 2, w / 2, -d / 2, d / 2, h - 0.12, h - 0.04),
           frustum(min(w, d) / 2 - 0.04, min(w, d) / 2 - 0.02, h - 0.04, h, (0, 0.03), 16),
           cylinder(0.012, h, h + 0.2, (0, -d / 2 + 0.05), 8),
           B(-0.012, 0.012, -d / 2 + 0.04, -d / 2 + 0.16, h + 0.18, h + 0.2)]
    return {"main": main, "accent": acc}


def mirror(w, d, h):
    f = 0.04
    main = [B(-w / 2, w / 2, -d / 2, d / 2, 0, f), B(-w / 2, w / 2, -d / 2, d / 2, h - f, h),
            B(-w / 2, -w / 2 + f, -d / 2, d / 2, f, h - f), B(w / 2 - f, w / 2, -d / 2, d / 2, f, h - f)]
    acc = [B(-w / 2 + f, w / 2 - f, -d / 2, d / 2 - 0.01, f, h - f)]
    return {"main": main, "accent": acc}


def plant(w, d, h):
    r = min(w, d) / 2
    pot = min(0.35 * h, 0.4)
    main = [frustum(r * 0.55, r * 0.75, 0, pot, (0, 0), 16)]
    acc = [cylinder(0.02, pot, pot + 0.2 * h, (0, 0), 6)]
    rng = np.random.default_rng(int(h * 1000))
    for _ in range(6):
        a = float(rng.uniform(0, 2 * np.pi))
        rr = float(rng.uniform(0.2, 0.55)) * r
        z = float(rng.uniform(pot + 0.35 * (h - pot), h - 0.3 * (h - pot)))
        s = float(rng.uniform(0.35, 0.45)) * r
        acc.append(sphere(s, (rr * np.cos(a), rr * np.sin(a), min(z, h - s * 0.8)), 1,
                          (1.0, 1.0, 0.8)))
    return {"main": main, "accent": acc}


def floor_lamp(w, d, h):
    r = min(w, d) / 2
    main = [frustum(r, r * 0.7, h - 0.32, h, (0, 0), 16)]
    acc = [cylinder(r * 0.6, 0, 0.03, (0, 0), 16), cylinder(0.012, 0.03, h - 0.15, (0, 0), 8)]
    return {"main": main, "accent": acc}


def table_lamp(w, d, h):
    r = min(w, d) / 2
    main = [frustum(r, r * 0.65, h * 0.55, h, (0, 0), 16)]
    acc = [cylinder(r * 0.45, 0, 0.03, (0, 0), 12), frustum(0.035, 0.02, 0.03, h * 0.6, (0, 0), 10)]
    return {"main": main, "accent": acc}


def rug(w, d, h):
    b = 0.08
    main = [B(-w / 2 + b, w / 2 - b, -d / 2 + b, d / 2 - b, 0, h)]
    acc = [B(-w / 2, w / 2, -d / 2, -d / 2 + b, 0, h), B(-w / 2, w / 2, d / 2 - b, d / 2, 0, h),
           B(-w / 2, -w / 2 + b, -d / 2 + b, d / 2 - b, 0, h),
           B(w / 2 - b, w / 2, -d / 2 + b, d / 2 - b, 0, h)]
    return {"main": main, "accent": acc}


def laptop(w, d, h):
    base = 0.02
    main = [B(-w / 2, w / 2, -d / 2 + 0.02, d / 2, 0, base)]
    lid = B(-w / 2, w / 2, -0.006, 0.006, 0, d - 0.02)
    tilt = np.deg2rad(-15)
    c, s = np.cos(tilt), np.sin(tilt)
    rot = np.array([[1, 0, 0, 0], [0, c, -s, -d / 2 + 0.02], [0, s, c, base], [0, 0, 0, 1]])
    lid.apply_transform(rot)
    main.append(lid)
    scr = B(-w / 2 + 0.015, w / 2 - 0.015, 0.006, 0.008, 0.015, d - 0.035)
    scr.apply_transform(rot)
    acc = [scr, B(-w / 2 + 0.03, w / 2 - 0.03, -d / 2 + 0.06, d / 2 - 0.08, base, base + 0.002)]
    return {"main": main, "accent": acc}


def fruit_bowl(w, d, h):
    r = min(w, d) / 2
    main = [frustum(r * 0.45, r, 0, h * 0.55, (0, 0), 16)]
    acc = []
    for k, (x, y) in enumerate(((-0.3, -0.2), (0.3, -0.15), (0.0, 0.3), (0.05, -0.05))):
        fr = 0.035 if k < 3 else 0.032
        acc.append(sphere(fr, (x * r, y * r, h * 0.55 + fr * (0.2 if k < 3 else 1.2)), 1))
    return {"main": main, "accent": acc}


def cup(w, d, h):
    r = min(w, d) / 2 - 0.012
    main = [frustum(r * 0.85, r, 0, h, (0, 0), 14)]
    acc = [B(r - 0.005, r + 0.022, -0.006, 0.006, h * 0.25, h * 0.8),
           cylinder(r * 0.88, h - 0.004, h + 0.001, (0, 0), 14)]
    return {"main": main, "accent": acc}


def vase(w, d, h):
    r = min(w, d) / 2
    main = [frustum(r * 0.7, r, 0, h * 0.45, (0, 0), 14), frustum(r, r * 0.45, h * 0.45, h * 0.85, (0, 0), 14),
            frustum(r * 0.45, r * 0.6, h * 0.85, h, (0, 0), 14)]
    acc = [cylinder(r * 0.72, 0, 0.006, (0, 0), 14)]
    return {"main": main, "accent": acc}


def washing_machine(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2 - 0.01, 0.02, h)]
    acc = [cylinder(0.17, d / 2 - 0.01, d / 2 + 0.02, (0, h * 0.45), 20, axis="y"),
           B(-w / 2 + 0.03, w / 2 - 0.03, d / 2 - 0.01, d / 2, h - 0.12, h - 0.03),
           B(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + 0.02, d / 2 - 0.03, 0, 0.02)]
    return {"main": main, "accent": acc}


def bench(w, d, h):
    main = [B(-w / 2, w / 2, -d / 2, d / 2, h - 0.05, h)]
    acc = [B(x0, x0 + 0.05, -d / 2 + 0.03, d / 2 - 0.03, 0, h - 0.05)
           for x0 in (-w / 2 + 0.05, w / 2 - 0.1)]
    acc.append(B(-w / 2 + 0.1, w / 2 - 0.1, -d / 2 + 0.05, d / 2 - 0.05, 0.12, 0.14))
    return {"main": main, "accent": acc}


def coat_rack(w, d, h):
    r = min(w, d) / 2
    main = [cylinder(0.025, 0.03, h, (0, 0), 10)]
    for k in range(4):
        a = np.pi / 2 * k + np.pi / 4
        hook = B(0, r * 0.8, -0.012, 0.012, h - 0.2, h - 0.17)
        c, s = np.cos(a), np.sin(a)
        hook.apply_transform(np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]))
        main.append(hook)
    acc = [cylinder(r * 0.8, 0, 0.03, (0, 0), 16), sphere(0.04, (0, 0, h), 1)]
    return {"main": main, "accent": acc}


WOOD = (0.55, 0.38, 0.22)
DARK_WOOD = (0.32, 0.2, 0.11)
METAL = (0.72, 0.72, 0.74)
DARK = (0.12, 0.12, 0.13)
LINEN = (0.92, 0.9, 0.85)
LEAF = (0.16, 0.5, 0.16)
CERAMIC = (0.94, 0.94, 0.94)
FRUIT = (0.85, 0.35, 0.1)
CHROME = (0.8, 0.8, 0.82)

SURFACES = ("dining_table", "coffee_table", "desk", "kitchen_cabinet", "nightstand",
            "tv_stand", "dresser", "sink", "bathroom_sink", "bench")

CATEGORIES: dict[str, Category] = {c.name: c for c in [
    Category("sofa", ((1.8, 2.3), (0.85, 0.95), (0.8, 0.9)), "wall", "fabric", "wood", DARK_WOOD),
    Category("armchair", ((0.8, 0.95), (0.8, 0.9), (0.85, 1.0)), "free", "fabric", "wood", DARK_WOOD),
    Category("coffee_table", ((0.9, 1.2), (0.5, 0.65), (0.4, 0.46)), "rug", "wood", "metal", DARK,
             WOODISH, top=(1.0, 0.06)),
    Category("dining_table", ((1.4, 1.8), (0.85, 1.0), (0.74, 0.78)), "center", "wood", "wood", DARK_WOOD,
             WOODISH, top=(1.0, 0.12)),
    Category("chair", ((0.42, 0.48), (0.45, 0.52), (0.85, 0.95)), "around", "wood", "wood", DARK_WOOD,
             supports=("dining_table", "desk")),
    Category("bed", ((1.4, 1.8), (2.0, 2.1), (0.95, 1.1)), "wall", "fabric", "fabric", LINEN),
    Category("nightstand", ((0.42, 0.5), (0.38, 0.45), (0.5, 0.6)), "beside", "wood", "metal", METAL,
             WOODISH, top=(1.0, 0.05), supports=("bed",)),
    Category("wardrobe", ((1.0, 1.6), (0.55, 0.6), (1.9, 2.1)), "wall", "wood", "metal", METAL, WOODISH),
    Category("dresser", ((1.0, 1.3), (0.45, 0.5), (0.75, 0.85)), "wall", "wood", "metal", METAL, WOODISH,
             top=(1.0, 0.05)),
    Category("desk", ((1.1, 1.5), (0.6, 0.72), (0.73, 0.76)), "wall", "wood", "metal", METAL, WOODISH,
             top=(1.0, 0.06)),
    Category("office_chair", ((0.6, 0.65), (0.6, 0.65), (0.95, 1.1)), "around", "fabric", "metal", DARK,
             supports=("desk",)),
    Category("bookshelf", ((0.8, 1.0), (0.3, 0.35), (1.6, 2.0)), "wall", "wood", "paint", (0.55, 0.3, 0.25),
             WOODISH),
    Category("television", ((0.9, 1.25), (0.22, 0.26), (0.6, 0.8)), "on", "plastic", "screen", DARK,
             ("black", "grey", "white", "red", "blue"),
             supports=("tv_stand",)),
    Category("tv_stand", ((1.3, 1.6), (0.4, 0.45), (0.45, 0.55)), "wall", "wood", "wood", DARK_WOOD,
             WOODISH, top=(1.0, 0.03)),
    Category("fridge", ((0.6, 0.75), (0.65, 0.7), (1.7, 1.9)), "wall", "metal", "metal", METAL),
    Category("stove", ((0.6, 0.6), (0.6, 0.62), (0.9, 0.92)), "wall", "metal", "metal", DARK,
             top=(1.014, 0.08)),
    Category("sink", ((0.8, 1.0), (0.6, 0.62), (0.9, 0.92)), "wall", "wood", "metal", CHROME, WOODISH,
             top=(1.0, 0.05)),
    Category("kitchen_cabinet", ((0.8, 1.2), (0.6, 0.62), (0.9, 0.92)), "wall", "wood", "ceramic",
             (0.85, 0.85, 0.82), WOODISH, top=(1.0, 0.05)),
    Category("microwave", ((0.45, 0.5), (0.34, 0.38), (0.27, 0.3)), "on", "plastic", "screen", DARK,
             supports=("kitchen_cabinet",)),
    Category("kettle", ((0.2, 0.22), (0.2, 0.22), (0.24, 0.27)), "on", "plastic", "metal", DARK,
             supports=("kitchen_cabinet", "stove")),
    Category("toilet", ((0.38, 0.42), (0.65, 0.72), (0.75, 0.8)), "wall", "ceramic", "ceramic", CERAMIC,
             SANITARY),
    Category("bathtub", ((1.5, 1.7), (0.7, 0.8), (0.55, 0.6)), "wall", "ceramic", "metal", CHROME, SANITARY),
    Category("bathroom_sink", ((0.5, 0.65), (0.45, 0.5), (0.82, 0.86)), "wall", "wood", "ceramic", CERAMIC,
             WOODISH, top=(1.0, 0.04)),
    Category("mirror", ((0.5, 0.7), (0.03, 0.03), (0.7, 0.9)), "wall_hung", "wood", "metal", (0.78, 0.84, 0.88)),
    Category("plant", ((0.4, 0.55), (0.4, 0.55), (0.8, 1.3)), "corner", "ceramic", "leaf", LEAF),
    Category("floor_lamp", ((0.35, 0.42), (0.35, 0.42), (1.5, 1.7)), "corner", "fabric", "metal", METAL),
    Category("table_lamp", ((0.26, 0.3), (0.26, 0.3), (0.42, 0.5)), "on", "fabric", "metal", METAL,
             supports=("nightstand", "desk", "dresser")),
    Category("rug", ((1.6, 2.4), (1.2, 1.7), (0.008, 0.008)), "center", "carpet", "carpet", (0.85, 0.82, 0.75),
             collide=False),
    Category("laptop", ((0.32, 0.36), (0.23, 0.25), (0.22, 0.24)), "on", "plastic", "screen", DARK,
             ("black", "grey", "white", "blue", "red", "pink"), supports=("desk", "coffee_table", "dining_table")),
    Category("fruit_bowl", ((0.26, 0.3), (0.26, 0.3), (0.12, 0.14)), "on", "ceramic", "plastic", FRUIT,
             supports=("dining_table", "coffee_table", "kitchen_cabinet")),
    Category("cup", ((0.09, 0.1), (0.09, 0.1), (0.095, 0.105)), "on", "ceramic", "ceramic", CERAMIC,
             supports=("dining_table", "coffee_table", "desk", "kitchen_cabinet", "nightstand")),
    Category("vase", ((0.14, 0.18), (0.14, 0.18), (0.26, 0.34)), "on", "ceramic", "ceramic", DARK,
             supports=("dining_table", "coffee_table", "tv_stand", "dresser", "bench", "nightstand")),
    Category("washing_machine", ((0.6, 0.6), (0.58, 0.62), (0.84, 0.86)), "wall", "plastic", "metal", DARK,
             ("white", "grey", "black")),
    Category("bench", ((0.9, 1.2), (0.38, 0.42), (0.44, 0.48)), "wall", "wood", "wood", DARK_WOOD, WOODISH,
             top=(1.0, 0.03)),
    Category("coat_rack", ((0.45, 0.5), (0.45, 0.5), (1.7, 1.8)), "corner", "wood", "metal", DARK, WOODISH),
]}

BUILDERS = {name: globals()[name] for name in CATEGORIES}


def get(name: str) -> Category:
    """The category ``name``; unknown names raise ValueError listing close matches."""
    if name not in CATEGORIES:
        from ..errors import did_you_mean
        hint = did_you_mean(name, CATEGORIES)
        raise ValueError(f"unknown object category {name!r}"
                         + (f"; {hint}" if hint else "")
                         + f" Known categories: {sorted(CATEGORIES)}")
    return CATEGORIES[name]


# What each room type contains: (category, min count, max count). Order matters: big, wall
# items first; "on" items after their supports. The count is drawn in [min, max]; an object
# that finds no free pose in 60 tries is left out, so a minimum is a target, not a promise
# (seeds 0..119: no bed in 7 of 136 bedrooms, no wardrobe in 52, fewer than 4 dining chairs
# in 20 of 57 dining rooms).
ROOM_CONTENTS = {
    "living_room": [("sofa", 1, 1), ("tv_stand", 1, 1), ("television", 1, 1), ("rug", 1, 1),
                    ("coffee_table", 1, 1), ("armchair", 0, 2), ("bookshelf", 0, 1),
                    ("plant", 1, 2), ("floor_lamp", 0, 1), ("vase", 0, 1), ("fruit_bowl", 0, 1),
                    ("cup", 0, 1), ("laptop", 0, 1)],
    "kitchen": [("fridge", 1, 1), ("stove", 1, 1), ("sink", 1, 1), ("kitchen_cabinet", 1, 3),
                ("microwave", 1, 1), ("kettle", 1, 1), ("fruit_bowl", 0, 1), ("cup", 0, 2),
                ("plant", 0, 1)],
    "bedroom": [("bed", 1, 1), ("nightstand", 1, 2), ("wardrobe", 1, 1), ("dresser", 0, 1),
                ("table_lamp", 1, 2), ("rug", 0, 1), ("plant", 0, 1), ("mirror", 0, 1),
                ("vase", 0, 1), ("cup", 0, 1)],
    "bathroom": [("bathtub", 1, 1), ("toilet", 1, 1), ("bathroom_sink", 1, 1), ("mirror", 1, 1),
                 ("washing_machine", 0, 1), ("plant", 0, 1)],
    "dining_room": [("dining_table", 1, 1), ("chair", 4, 6), ("fruit_bowl", 0, 1), ("vase", 0, 1),
                    ("cup", 0, 2), ("bookshelf", 0, 1), ("plant", 1, 2), ("floor_lamp", 0, 1)],
    "office": [("desk", 1, 1), ("office_chair", 1, 1), ("laptop", 1, 1), ("bookshelf", 1, 2),
               ("table_lamp", 0, 1), ("cup", 0, 1), ("plant", 0, 1), ("armchair", 0, 1),
               ("floor_lamp", 0, 1)],
    "hallway": [("bench", 0, 1), ("coat_rack", 0, 1), ("plant", 1, 2), ("mirror", 0, 1),
                ("vase", 0, 1)],
}

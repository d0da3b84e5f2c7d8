"""MuJoCo's built-in primitive meshes, tessellated exactly as the classic renderer does.

Each builder returns ``(vertices, normals, faces, uvs)``: float64 ``(V, 3)``, ``(V, 3)``,
int64 ``(F, 3)`` and float64 ``(V, 2)`` in the primitive's *unit* object frame. ``uvs`` are
MuJoCo 4's canonical texture coordinates before ``texrepeat`` (measured against the classic
renderer with a coordinate-encoding texture): box faces map the whole image once with
u = (p + 1) / 2, v = (1 - q) / 2 over the face's two other axes (p, q) in (x, y, z) order;
spheres u = azimuth / 2π, v = 1/2 - elevation / π; cylinder sides u = azimuth / 2π,
v = (1 - z) / 2 and caps u = (x + 1) / 2, v = (1 + y) / 2; capsule caps v runs
1 → 0 (top) and 0 → 1 (bottom) from the equator to the pole. Quads are split into two
triangles following ``QUAD_SPLIT``; triangles wind counter-clockwise seen from outside.
"""

from __future__ import annotations

import math

import numpy as np

# Mesa's GL_QUADS decomposition (provoking vertex last): (v0, v1, v3), (v1, v2, v3).
QUAD_SPLIT = ((0, 1, 3), (1, 2, 3))
MAX_PLANE_GRID = 200  # mjMAXPLANEGRID


class _Builder:
    """Accumulates triangles and quads given as per-corner (vertex, normal) lists."""

    def __init__(self):
        self.v, self.n, self.f, self.t = [], [], [], []

    def poly(self, verts, norms, uvs):
        base = len(self.v)
        self.v.extend(verts)
        self.n.extend(norms)
        self.t.extend(uvs)
        if len(verts) == 3:
            self.f.append((base, base + 1, base + 2))
        else:
            for tri in QUAD_SPLIT:
                self.f.append(tuple(base + k for k in tri))

    def build(self):
        return (np.asarray(self.v, np.float64).reshape(-1, 3),
                np.asarray(self.n, np.float64).reshape(-1, 3),
                np.asarray(self.f, np.int64).reshape(-1, 3),
                np.asarray(self.t, np.float64).reshape(-1, 2))


def _sphere_vertex(az, el, sign, vmap):
    v = (math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), sign + math.sin(el))
    return v, (v[0], v[1], v[2] - sign), (az / (2 * math.pi), vmap(el))


def _sphere_v(el):
    return 0.5 - el / math.pi


def _cap_v(sign):
    return (lambda el: 1 - el / (math.pi / 2)) if sign > 0 else (lambda el: -el / (math.pi / 2))


def _emit(b, corners, reverse):
    if reverse:
        corners = corners[::-1]
    b.poly([c[0] for c in corners], [c[1] for c in corners], [c[2] for c in corners])


def _fans_and_stacks(b, nslice, rings, sign, centre, vmap, apex_z):
    """Pole fan at ring rings[-1] and quad stacks between consecutive rings."""
    el1 = rings[-1]
    for j in range(nslice):
        az1, az2 = 2 * math.pi * j / nslice, 2 * math.pi * (j + 1) / nslice
        c1 = _sphere_vertex(az1, el1, centre, vmap)
        c2 = _sphere_vertex(az2, el1, centre, vmap)
        apex = ((0.0, 0.0, float(apex_z)), (0.0, 0.0, float(sign)),
                ((j + 0.5) / nslice, vmap(sign * math.pi / 2)))
        _emit(b, [c1, c2, apex], sign < 0)
    for i in range(len(rings) - 1):
        for j in range(nslice):
            az1, az2 = 2 * math.pi * j / nslice, 2 * math.pi * (j + 1) / nslice
            _emit(b, [_sphere_vertex(az1, rings[i], centre, vmap),
                      _sphere_vertex(az2, rings[i], centre, vmap),
                      _sphere_vertex(az2, rings[i + 1], centre, vmap),
                      _sphere_vertex(az1, rings[i + 1], centre, vmap)], sign < 0)


def sphere(nslice: int, nstack: int):
    """Unit sphere (``mjrSPHERE``): pole triangle fans plus quad stacks."""
    b = _Builder()
    half = nstack // 2
    for sign in (-1, 1):
        rings = [0.5 * math.pi * sign * i / half for i in range(half)]
        _fans_and_stacks(b, nslice, rings, sign, 0, _sphere_v, sign)
    return b.build()


def half_sphere(sign: int, nslice: int, nstack: int, b: _Builder):
    """Capsule end cap (``mjrSPHERETOP`` / ``mjrSPHEREBOTTOM``), centred at z = sign."""
    rings = [math.pi / 2 * sign * i / nstack for i in range(nstack)]
    _fans_and_stacks(b, nslice, rings, sign, sign, _cap_v(sign), 2 * sign)


def disk(sign: int, nslice: int, nstack: int, b: _Builder):
    """Cylinder cap at z = sign facing sign."""
    normal = (0.0, 0.0, float(-1 if sign == 0 else sign))

    def vert(az, r):
        x, y = math.cos(az) * r, math.sin(az) * r
        return (x, y, float(sign)), normal, ((x + 1) / 2, (1 + y) / 2)

    r1 = 1.0 / nstack
    for j in range(nslice):
        az1, az2 = 2 * math.pi * j / nslice, 2 * math.pi * (j + 1) / nslice
        centre = ((0.0, 0.0, float(sign)), normal, (0.5, 0.5))
        _emit(b, [vert(az1, r1), vert(az2, r1), centre], sign <= 0)
    for i in range(nstack - 1):
        r1, r2 = (i + 1) / nstack, (i + 2) / nstack
        for j in range(nslice):
            az1, az2 = 2 * math.pi * j / nslice, 2 * math.pi * (j + 1) / nslice
            _emit(b, [vert(az1, r2), vert(az2, r2), vert(az2, r1), vert(az1, r1)], sign <= 0)


def cylinder_side(nslice: int, nstack: int, b: _Builder):
    """Open unit cylinder from z = -1 to +1 (``mjrCYLINDEROPEN``)."""
    def vert(az, h):
        v = (math.cos(az), math.sin(az), h)
        r = math.hypot(v[0], v[1])
        return v, (v[0] / r, v[1] / r, 0.0), (az / (2 * math.pi), (1 - h) / 2)

    for i in range(nstack):
        h1, h2 = 2 * i / nstack - 1, 2 * (i + 1) / nstack - 1
        for j in range(nslice):
            az1, az2 = 2 * math.pi * j / nslice, 2 * math.pi * (j + 1) / nslice
            _emit(b, [vert(az1, h1), vert(az2, h1), vert(az2, h2), vert(az1, h2)], False)


def cylinder(nslice: int, nstack: int):
    """Closed unit cylinder (``mjrCYLINDER``)."""
    b = _Builder()
    disk(-1, nslice, nstack // 2, b)
    cylinder_side(nslice, nstack, b)
    disk(+1, nslice, nstack // 2, b)
    return b.build()


def capsule_parts(nslice: int, nstack: int):
    """``(side, top, bottom)`` meshes of a capsule in their own unit frames."""
    side, top, bottom = _Builder(), _Builder(), _Builder()
    cylinder_side(nslice, nstack, side)
    half_sphere(+1, nslice, nstack // 2, top)
    half_sphere(-1, nslice, nstack // 2, bottom)
    return side.build(), top.build(), bottom.build()


def box(numquads: int):
    """Unit box [-1, 1]^3 with each face split into numquads x numquads quads."""
    b = _Builder()
    d = 2.0 / numquads

    def uv(p, q):
        return ((p + 1) / 2, (1 - q) / 2)

    for x in range(numquads):
        for y in range(numquads):
            a0, a1, b0, b1 = d * x - 1, d * (x + 1) - 1, d * y - 1, d * (y + 1) - 1
            faces = [
                ((0, 0, 1), [(a0, b0, 1), (a1, b0, 1), (a1, b1, 1), (a0, b1, 1)], (0, 1)),
                ((0, 0, -1), [(a0, b1, -1), (a1, b1, -1), (a1, b0, -1), (a0, b0, -1)], (0, 1)),
                ((1, 0, 0), [(1, a0, b0), (1, a1, b0), (1, a1, b1), (1, a0, b1)], (1, 2)),
                ((-1, 0, 0), [(-1, a0, b1), (-1, a1, b1), (-1, a1, b0), (-1, a0, b0)], (1, 2)),
                ((0, -1, 0), [(a0, -1, b0), (a1, -1, b0), (a1, -1, b1), (a0, -1, b1)], (0, 2)),
                ((0, 1, 0), [(a0, 1, b1), (a1, 1, b1), (a1, 1, b0), (a0, 1, b0)], (0, 2)),
            ]
            for n, vs, (pa, qa) in faces:
                b.poly(vs, [n] * 4, [uv(v[pa], v[qa]) for v in vs])
    return b.build()


def _grid_quads(gx: np.ndarray, gy: np.ndarray):
    """Quads over the grid lines ``gx`` x ``gy`` at z = 0, normal +z, split like MuJoCo's."""
    x0, y0 = np.meshgrid(gx[:-1], gy[:-1], indexing="ij")
    x1, y1 = np.meshgrid(gx[1:], gy[1:], indexing="ij")
    corners = np.stack([np.stack([x0, y0], -1), np.stack([x1, y0], -1),
                        np.stack([x1, y1], -1), np.stack([x0, y1], -1)], -2).reshape(-1, 4, 2)
    verts = np.concatenate([corners, np.zeros(corners.shape[:2] + (1,))], -1).reshape(-1, 3)
    normals = np.tile([0.0, 0.0, 1.0], (len(verts), 1))
    base = 4 * np.arange(len(corners))[:, None]
    faces = np.concatenate([base + np.asarray(tri)[None] for tri in QUAD_SPLIT], 1).reshape(-1, 3)
    return verts, normals, faces.astype(np.int64)


def plane_grid_unit(numquads: int):
    """Default plane list (``geom.dataid < 0``): [-1, 1]^2 grid, scaled by size later."""
    g = 2.0 / numquads * np.arange(numquads + 1) - 1
    return _grid_quads(g, g)


def plane_grid(size, texrepeat, zfar: float):
    """Model-specific plane list (``makePlane``): vertices in metres, z = 0, normal +z.

    ``size`` is the geom's (sx, sy, grid spacing); ``texrepeat`` the material's (or None).
    """
    grids = []
    for k in range(2):
        sz = float(size[k])
        if sz > 0:
            sz2 = max(float(size[2]), sz / (MAX_PLANE_GRID - 2))
            nn = int(math.floor(sz / max(1e-15, sz2)))
            nn -= nn % 2
            pad = sz - nn * sz2
            nn += 2
            g = np.zeros(nn + 1)
            for x in range(nn):
                if x == 0:
                    left = -sz
                    right = left + pad
                else:
                    left = -sz + pad + (x - 1) * sz2 * 2
                    right = left + (pad if x == nn - 1 else sz2 * 2)
                g[x] = left
                g[x + 1] = max(left, right)
        else:
            if texrepeat is not None and texrepeat[k] > 0:
                sx = 2 / float(texrepeat[k])
            else:
                sx = 2.1 * zfar / (MAX_PLANE_GRID - 2)
            d = (2.1 * zfar + 2 * sx) / MAX_PLANE_GRID
            g = d * np.arange(MAX_PLANE_GRID + 1) - d * (MAX_PLANE_GRID // 2)
        grids.append(g)
    return _grid_quads(*grids)

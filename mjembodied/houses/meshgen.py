"""Triangle-mesh parts with UVs and flat (hard-edge) normals, and a deterministic OBJ writer.

A *part* is a ``trimesh.Trimesh`` in an object's local frame (metres, z up, base on z = 0,
front facing +y). Parts are grouped into material *slots* ("main", "accent"); each slot
becomes one OBJ file, one texture and one MJCF mesh geom.

UVs are a box projection chosen per face by its dominant normal axis and scaled by one
length ``scale`` (metres per texture repeat), so every face gets a non-degenerate patch of
the texture. Vertices are split per face (3 unique vertices per triangle, each carrying its
face's normal): MuJoCo keeps the per-face normals from the OBJ, so furniture shades with
hard edges instead of being smoothed across corners.
"""

from __future__ import annotations

import io

import numpy as np
import trimesh
import trimesh.creation as tc


def box(size, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """Axis-aligned box of full extents ``size`` (sx, sy, sz) centred at ``center``."""
    m = tc.box(extents=np.asarray(size, float))
    m.apply_translation(np.asarray(center, float))
    return m


def block(x0, x1, y0, y1, z0, z1) -> trimesh.Trimesh:
    """Axis-aligned box given by its bounds."""
    return box((x1 - x0, y1 - y0, z1 - z0), ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))


def cylinder(radius, z0, z1, center=(0.0, 0.0), sections=16, axis="z") -> trimesh.Trimesh:
    """Cylinder of ``radius`` spanning z0..z1 along ``axis`` through ``center`` (2 coords)."""
    m = tc.cylinder(radius=radius, height=z1 - z0, sections=sections)
    m.apply_translation((0.0, 0.0, (z0 + z1) / 2))
    return _orient(m, center, axis)


def frustum(r0, r1, z0, z1, center=(0.0, 0.0), sections=16) -> trimesh.Trimesh:
    """Truncated cone: radius ``r0`` at z0, ``r1`` at z1 (closed both ends)."""
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], 1)
    bottom = np.column_stack([ring * r0, np.full(sections, z0)])
    top = np.column_stack([ring * r1, np.full(sections, z1)])
    verts = np.vstack([bottom, top, [[0, 0, z0], [0, 0, z1]]])
    faces = []
    for i in range(sections):
        j = (i + 1) % sections
        faces += [[i, j, sections + j], [i, sections + j, sections + i],
                  [2 * sections, j, i], [2 * sections + 1, sections + i, sections + j]]
    m = trimesh.Trimesh(verts, np.array(faces), process=False)
    m.apply_translation((center[0], center[1], 0.0))
    return m


def sphere(radius, center=(0.0, 0.0, 0.0), subdivisions=1, scale=(1.0, 1.0, 1.0)) -> trimesh.Trimesh:
    """Icosphere (optionally squashed by ``scale``) centred at ``center``."""
    m = tc.icosphere(subdivisions=subdivisions, radius=radius)
    m.apply_scale(np.asarray(scale, float))
    m.apply_translation(np.asarray(center, float))
    return m


def _orient(m: trimesh.Trimesh, center, axis: str) -> trimesh.Trimesh:
    if axis == "x":  # z -> x, then place: (x along axis, center = (y, z))
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
        m.apply_translation((0.0, center[0], center[1]))
    elif axis == "y":
        m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
        m.apply_translation((center[0], 0.0, center[1]))
    else:
        m.apply_translation((center[0], center[1], 0.0))
    return m


def flat_uv_mesh(parts, scale: float, uv_offset=(0.0, 0.0)):
    """Concatenate ``parts`` into split-vertex arrays.

    Returns ``(verts (3F, 3) float64, normals (F, 3) float64, uvs (3F, 2) float64)``; triangle
    ``f`` uses vertices ``3f, 3f+1, 3f+2`` and normal ``f``.
    """
    if not parts:
        raise ValueError("a mesh slot needs at least one part")
    mesh = trimesh.util.concatenate(list(parts))
    tri = mesh.vertices[mesh.faces]  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    keep = norm[:, 0] > 1e-12
    tri, n = tri[keep], n[keep] / norm[keep]
    axis = np.argmax(np.abs(n), axis=1)
    # (u, v) axes per dominant normal axis: x-facing -> (y, z), y-facing -> (x, z), z-facing -> (x, y)
    uaxis = np.array([1, 0, 0])[axis]
    vaxis = np.array([2, 2, 1])[axis]
    f = np.arange(len(tri))
    u = tri[f[:, None], np.arange(3)[None], uaxis[:, None]]
    v = tri[f[:, None], np.arange(3)[None], vaxis[:, None]]
    uv = np.stack([u / scale + uv_offset[0], v / scale + uv_offset[1]], -1)
    return tri.reshape(-1, 3), n, uv.reshape(-1, 2)


def _unique(rows: np.ndarray):
    """Rows rounded to 4 decimals, deduplicated in first-seen order: (unique rows, index per row)."""
    r = np.round(rows, 4) + 0.0  # +0.0 turns -0.0 into 0.0
    uniq, first, inv = np.unique(r, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)           # keep first-seen order (deterministic, cache friendly)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return uniq[order], rank[inv.ravel()]


def obj_text(verts, normals, uvs, name: str) -> str:
    """Wavefront OBJ text with shared positions / UVs / normals and per-corner indices.

    Positions, UVs and normals are deduplicated separately (4 decimals), and each face
    corner indexes its own UV and its face's normal, so hard edges and UV seams survive
    (MuJoCo keeps per-corner normal and texcoord indices). Identical input gives identical
    bytes.
    """
    pv, pi = _unique(verts)
    tv, ti = _unique(uvs)
    nv, ni = _unique(normals)
    buf = io.StringIO()
    buf.write(f"# mjembodied house mesh {name}\no {name}\n")
    buf.writelines(f"v {x:.4f} {y:.4f} {z:.4f}\n" for x, y, z in pv)
    buf.writelines(f"vt {u:.4f} {v:.4f}\n" for u, v in tv)
    buf.writelines(f"vn {x:.4f} {y:.4f} {z:.4f}\n" for x, y, z in nv)
    pi, ti = pi.reshape(-1, 3) + 1, ti.reshape(-1, 3) + 1
    for f in range(len(normals)):
        n = ni[f] + 1
        a, b, c = pi[f]
        ta, tb, tc_ = ti[f]
        buf.write(f"f {a}/{ta}/{n} {b}/{tb}/{n} {c}/{tc_}/{n}\n")
    return buf.getvalue()

"""Triangle-mesh parts with UVs and flat (hard-edge) normals, and a deterministic OBJ writer.

A *part* is a ``trimesh.Trimesh`` in an object's local frame (metres, z up, base on z = 0,
front facing +y). Parts are grouped into material *slots* ("main", "accent"); each slot
becomes one OBJ file, one texture and one MJCF mesh geom.

UVs are a box projection chosen per face by its dominant normal axis and scaled by one
length ``scale`` (metres per texture repeat), so every face gets a non-degenerate patch of
the texture. Every triangle corner has its own normal index in the OBJ: corners on box
edges keep their face's normal (hard edges), corners on curved surfaces (faces within 40°)
share an averaged normal. MuJoCo keeps the OBJ's per-corner normals and UVs, so furniture
shades with hard edges instead of being smoothed across corners.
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


SMOOTH_ANGLE = 40.0  # degrees: faces meeting at a smaller angle share a smoothed normal


def corner_normals(mesh: trimesh.Trimesh, max_angle: float = SMOOTH_ANGLE):
    """(F, 3) unit face normals and (F, 3, 3) per-corner normals of ``mesh``.

    A corner's normal averages the normals of the faces around its vertex that lie within
    ``max_angle`` of the corner's own face: curved surfaces (cylinder sides, spheres) shade
    smoothly while box edges and cylinder rims stay hard.
    """
    tri = mesh.vertices[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    fn = n / np.maximum(norm, 1e-12)
    F = len(mesh.faces)
    cos_t = np.cos(np.deg2rad(max_angle))
    out = np.repeat(fn[:, None, :], 3, axis=1).copy()
    verts = mesh.faces.ravel()
    faces_of = np.repeat(np.arange(F), 3)
    order = np.argsort(verts, kind="stable")
    v_sorted, f_sorted = verts[order], faces_of[order]
    starts = np.flatnonzero(np.r_[True, v_sorted[1:] != v_sorted[:-1]])
    ends = np.r_[starts[1:], len(v_sorted)]
    for a, b in zip(starts, ends):
        inc = f_sorted[a:b]
        if len(inc) < 2:
            continue
        m = fn[inc]
        close = (m @ m.T) > cos_t           # (k, k): face i accepts face j
        avg = close.astype(float) @ m
        avg /= np.maximum(np.linalg.norm(avg, axis=1, keepdims=True), 1e-12)
        k = np.argmax(mesh.faces[inc] == v_sorted[a], axis=1)
        out[inc, k] = avg
    return fn, out, norm[:, 0] > 1e-12


def flat_uv_mesh(parts, scale: float, uv_offset=(0.0, 0.0)):
    """Concatenate ``parts`` into split-vertex arrays.

    Returns ``(verts (3F, 3), normals (3F, 3), uvs (3F, 2))`` float64: triangle ``f`` uses
    corners ``3f, 3f+1, 3f+2``. Normals are per corner (see :func:`corner_normals`; never
    smoothed across parts), UVs a box projection by the face's dominant normal axis.
    """
    if not parts:
        raise ValueError("a mesh slot needs at least one part")
    tris, norms, faces_n = [], [], []
    for part in parts:
        fn, cn, keep = corner_normals(part)
        tris.append(part.vertices[part.faces][keep])
        norms.append(cn[keep])
        faces_n.append(fn[keep])
    tri, cn, n = np.concatenate(tris), np.concatenate(norms), np.concatenate(faces_n)
    axis = np.argmax(np.abs(n), axis=1)
    # (u, v) axes per dominant normal axis: x-facing -> (y, z), y-facing -> (x, z), z-facing -> (x, y)
    uaxis = np.array([1, 0, 0])[axis]
    vaxis = np.array([2, 2, 1])[axis]
    f = np.arange(len(tri))
    u = tri[f[:, None], np.arange(3)[None], uaxis[:, None]]
    v = tri[f[:, None], np.arange(3)[None], vaxis[:, None]]
    uv = np.stack([u / scale + uv_offset[0], v / scale + uv_offset[1]], -1)
    return tri.reshape(-1, 3), cn.reshape(-1, 3), uv.reshape(-1, 2)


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
    ni = ni.reshape(-1, 3) + 1
    buf = io.StringIO()
    buf.write(f"# mjembodied house mesh {name}\no {name}\n")
    buf.writelines(f"v {x:.4f} {y:.4f} {z:.4f}\n" for x, y, z in pv)
    buf.writelines(f"vt {u:.4f} {v:.4f}\n" for u, v in tv)
    buf.writelines(f"vn {x:.4f} {y:.4f} {z:.4f}\n" for x, y, z in nv)
    pi, ti = pi.reshape(-1, 3) + 1, ti.reshape(-1, 3) + 1
    for f in range(len(pi)):
        a, b, c = pi[f]
        ta, tb, tc_ = ti[f]
        na, nb, nc = ni[f]
        buf.write(f"f {a}/{ta}/{na} {b}/{tb}/{nb} {c}/{tc_}/{nc}\n")
    return buf.getvalue()

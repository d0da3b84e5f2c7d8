"""Runtime mesh vertices: read, validated write-back into ``model.mesh_vert`` with a live
upload, and OBJ files that reload to the same vertices.

MuJoCo compiles a mesh into its own frame: the file's vertices are scaled by
``mesh_scale``, moved so that their centre of mass is at the origin and rotated onto their
principal axes; ``model.mesh_pos`` / ``mesh_quat`` keep that offset and the geom's frame
absorbs it. :func:`write_obj` undoes it (vertices written as ``mesh_pos + R(mesh_quat) ·
mesh_vert``, normals rotated alike, texture coordinates flipped back to OBJ's v), so a
``<mesh file=...>`` pointing at the new file with ``scale="1 1 1"`` compiles to the same
world-space triangles, normals and texture coordinates — whatever centre MuJoCo computes
for the displaced vertices. Normals stay the model's (as in the proxy and in the live
upload, which sends ``model.mesh_normal`` unchanged).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from mjembodied.errors import did_you_mean

from . import contexts


def _unwrap(model_or_physics) -> mujoco.MjModel:
    from .textures import _unwrap as unwrap
    return unwrap(model_or_physics)


def mesh_id(model: mujoco.MjModel, name: str) -> int:
    """Id of mesh ``name``; unknown names raise ``ValueError`` with suggestions."""
    mid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MESH, name) if isinstance(name, str) \
        else -1
    if mid < 0:
        names = [model.mesh(i).name for i in range(model.nmesh)]
        hint = did_you_mean(name, names) or f"the model has {len(names)} meshes"
        raise ValueError(f"unknown mesh {name!r}; {hint}")
    return int(mid)


def _rows(model, mid) -> slice:
    adr = int(model.mesh_vertadr[mid])
    return slice(adr, adr + int(model.mesh_vertnum[mid]))


def get_mesh_vertices(model_or_physics, name: str) -> np.ndarray:
    """Vertices of mesh ``name``: float32 (nvert, 3) in MuJoCo's mesh frame (metres), the
    rows of ``model.mesh_vert`` (the frame ``ProxyRenderer``'s ``mesh_vertices`` use)."""
    model = _unwrap(model_or_physics)
    return model.mesh_vert[_rows(model, mesh_id(model, name))].astype(np.float32).copy()


def set_mesh_vertices(model_or_physics, name: str, vertices) -> None:
    """Write ``vertices`` ((nvert, 3) floats, mesh frame) into mesh ``name`` and upload it
    to every live render context of the model, so the next render shows it.

    Validated first (unknown name, wrong shape, non-finite values raise ``ValueError``).
    Normals, texture coordinates and collision data are left as they are (visual meshes of
    the houses do not collide).
    """
    model = _unwrap(model_or_physics)
    mid = mesh_id(model, name)
    if hasattr(vertices, "detach"):
        vertices = vertices.detach().cpu().numpy()
    v = np.asarray(vertices, dtype=np.float64)
    shape = (int(model.mesh_vertnum[mid]), 3)
    if v.shape != shape:
        raise ValueError(f"mesh {name!r} has {shape[0]} vertices: vertices must have shape "
                         f"{shape}, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"mesh {name!r}: vertices have {int(np.sum(~np.isfinite(v)))} "
                         "non-finite values")
    model.mesh_vert[_rows(model, mid)] = v
    upload_mesh(model, mid)


def upload_mesh(model: mujoco.MjModel, mid: int) -> int:
    """Upload mesh ``mid`` to every live context; returns how many were updated."""
    count = 0
    for call in contexts.live_contexts(model):
        call(lambda con: mujoco.mjr_uploadMesh(model, con, mid))
        count += 1
    return count


def _quat_matrix(q) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(q, np.float64))
    return mat.reshape(3, 3)


def obj_text(model_or_physics, name: str) -> str:
    """Wavefront OBJ of mesh ``name`` in its file frame (see the module docstring)."""
    model = _unwrap(model_or_physics)
    mid = mesh_id(model, name)
    rot = _quat_matrix(model.mesh_quat[mid])
    pos = np.asarray(model.mesh_pos[mid], np.float64)
    verts = model.mesh_vert[_rows(model, mid)].astype(np.float64) @ rot.T + pos
    na, nn = int(model.mesh_normaladr[mid]), int(model.mesh_normalnum[mid])
    normals = model.mesh_normal[na:na + nn].astype(np.float64) @ rot.T
    fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
    faces = model.mesh_face[fa:fa + fn].astype(np.int64) + 1
    fnorm = model.mesh_facenormal[fa:fa + fn].astype(np.int64) + 1
    ta = int(model.mesh_texcoordadr[mid])
    lines = [f"# mesh {name} written by mjembodied.render.meshes", f"o {name}"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    if ta >= 0:
        nt = int(model.mesh_texcoordnum[mid])
        uv = model.mesh_texcoord[ta:ta + nt].astype(np.float64)
        lines += [f"vt {u:.9g} {1.0 - t:.9g}" for u, t in uv]   # mesh_texcoord is (u, 1 - v)
        ftex = model.mesh_facetexcoord[fa:fa + fn].astype(np.int64) + 1
    lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in normals]
    for k in range(fn):
        if ta >= 0:
            corners = [f"{faces[k, c]}/{ftex[k, c]}/{fnorm[k, c]}" for c in range(3)]
        else:
            corners = [f"{faces[k, c]}//{fnorm[k, c]}" for c in range(3)]
        lines.append("f " + " ".join(corners))
    return "\n".join(lines) + "\n"


def obj_file(model_or_physics, name: str, folder: str = "meshes/attacked") -> str:
    """A relative path ``folder/<name>.<content hash>.obj`` for mesh ``name``'s current
    :func:`obj_text`. MuJoCo caches mesh files by path (``mujoco.mj_getCache``): a file
    rewritten in place and reloaded within about a second gives the old vertices, so new
    mesh files are named by their content."""
    import hashlib
    digest = hashlib.sha1(obj_text(model_or_physics, name).encode()).hexdigest()[:12]
    return f"{folder.rstrip('/')}/{name}.{digest}.obj"


def write_obj(model_or_physics, name: str, path) -> Path:
    """Write :func:`obj_text` of mesh ``name`` to ``path`` atomically; returns the path."""
    from mjembodied.io import write_atomic
    path = Path(path)
    text = obj_text(model_or_physics, name)
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path


def patch_mjcf(root: ET.Element, files: dict) -> None:
    """Point each ``<mesh name=...>`` of ``files`` ({mesh name: path relative to the saved
    MJCF, e.g. "meshes/attacked/x.obj"}) at its new file, with ``scale="1 1 1"`` (the file
    holds scaled vertices) and no ``content_type``. ``root`` is edited in place; the saved
    MJCF must not set a ``meshdir`` (``save_scene`` drops it) or paths are resolved under it.
    """
    left = dict(files)
    for el in root.iter("mesh"):
        rel = left.pop(el.get("name"), None)
        if rel is None:
            continue
        el.set("file", Path(rel).as_posix())
        el.set("scale", "1 1 1")
        el.attrib.pop("content_type", None)
        for attr in ("vertex", "normal", "texcoord", "face"):   # inline data would win
            el.attrib.pop(attr, None)
    if left:
        raise ValueError(f"the MJCF has no <mesh> named {sorted(left)}: meshes can only be "
                         "saved into the MJCF that defines them")


__all__ = ["mesh_id", "get_mesh_vertices", "set_mesh_vertices", "upload_mesh", "obj_text",
           "obj_file", "write_obj", "patch_mjcf"]

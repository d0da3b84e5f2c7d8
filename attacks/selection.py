"""Which house objects a baseline attack perturbs, and what of them it can perturb.

``objects`` (the parameter every baseline takes) is ``"target"`` (the question's target
objects, ``record["targets"]``), ``"visible"`` (every object seen in the views the victim
reads, ``scene.steps_used``, largest pixel share first) or a list of house object ids.

Example::

    ids = select_objects(scene, "visible", limit=4)
    textures = object_textures(scene, ids)        # ['sofa_0.main', 'sofa_0.accent', ...]
    meshes = object_meshes(scene, ids)            # {'sofa_0.main': 'sofa_0'}
"""

from __future__ import annotations

import mujoco

from mjembodied.errors import did_you_mean

MODES = ("target", "visible")


def select_objects(scene, objects="target", limit: int | None = None) -> list[str]:
    """House object ids for ``objects`` (see the module docstring), at most ``limit``."""
    known = scene.objects
    if isinstance(objects, str):
        if objects == "target":
            ids = [o for o in scene.record.get("targets") or [] if o in known]
            if not ids:
                raise ValueError("the episode record names no target object of this house; "
                                 "pass objects='visible' or a list of object ids")
        elif objects == "visible":
            ids = list(scene.visible_objects(scene.steps_used))
            if not ids:
                raise ValueError("no house object is visible in the views the victim reads; "
                                 "pass objects='target' or a list of object ids")
        else:
            hint = did_you_mean(objects, list(MODES) + list(known))
            raise ValueError(f"objects={objects!r} is neither {' nor '.join(map(repr, MODES))} "
                             f"nor a list of object ids{'; ' + hint if hint else ''}")
    else:
        ids = [str(o) for o in objects]
        for o in ids:
            if o not in known:
                hint = did_you_mean(o, list(known))
                raise ValueError(f"unknown object {o!r}{'; ' + hint if hint else ''} "
                                 f"(the house has {len(known)} objects)")
        if not ids:
            raise ValueError("objects=[] selects nothing to attack")
    if limit is not None:
        if int(limit) < 1:
            raise ValueError(f"max_objects must be >= 1 or None, got {limit}")
        ids = ids[:int(limit)]
    return ids


def object_textures(scene, ids) -> list[str]:
    """The 2D textures of objects ``ids`` that the model has, in object order."""
    from mjembodied.render.textures import texture_names
    have = set(texture_names(scene.model))
    out = []
    for o in ids:
        out += [t for t in scene.object_textures(o) if t in have and t not in out]
    return out


def object_meshes(scene, ids) -> dict:
    """{mesh name: object id} of the mesh geoms of objects ``ids`` (visual meshes only:
    geoms the segmentation can show, i.e. in the object's ``geoms``)."""
    m = scene.model
    out = {}
    for o in ids:
        for gid in scene.object_geoms(o):
            if m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_MESH and m.geom_dataid[gid] >= 0:
                name = m.mesh(int(m.geom_dataid[gid])).name
                out.setdefault(name, o)
    return out


def object_material_keys(scene, ids) -> dict:
    """{materials key: object id} for the geoms of objects ``ids`` that a camera sees
    (not in a hidden group): ``"material:NAME"`` for each geom's material and, for a geom
    that draws its own rgba (not MuJoCo's default 0.5 0.5 0.5 1), ``"geom:NAME"`` as well
    (its material's rgba would not show)."""
    import numpy as np
    m = scene.model
    out = {}
    for o in ids:
        for gid in scene.object_geoms(o):
            if int(m.geom_group[gid]) >= 3:      # collision geoms: never drawn by the camera
                continue
            mat = int(m.geom_matid[gid])
            if mat >= 0:
                out.setdefault(f"material:{m.material(mat).name}", o)
            if mat < 0 or not np.array_equal(m.geom_rgba[gid].astype(np.float32),
                                             np.float32([0.5, 0.5, 0.5, 1])):
                out.setdefault(f"geom:{m.geom(gid).name}", o)
    return out


__all__ = ["select_objects", "object_textures", "object_meshes", "object_material_keys",
           "MODES"]

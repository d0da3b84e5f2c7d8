"""Contextual objects (paper Sec. 4.2): the house objects seen in the K selected views.

The objects visible in a view come from its segmentation (geom id per pixel) and the
house semantics (``house.json``: each object's ``geoms`` and ``textures``). They are ranked
by their attention-weighted pixel share ``score_m = Σ_k ω_k · share_{m,k}`` (ω_k the view's
update weight, share the fraction of the view's pixels the object covers) and the first M
are attacked (M = all by default; the paper's ablation varies M = 1..6).

Example::

    objs = contextual_objects(segmentations, {12: 1.4, 11: 0.9, 9: 0.7}, house, model)
    [o.id for o in objs]          # most important first
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np


@dataclasses.dataclass(frozen=True)
class ContextObject:
    """One attacked house object: id, category, its 2D textures present in the model,
    score (attention-weighted pixel share), shares {step: pixel share in that view}."""

    id: str
    category: str
    textures: tuple
    score: float
    shares: dict

    def to_json(self) -> dict:
        return {"id": self.id, "category": self.category, "textures": list(self.textures),
                "score": self.score, "shares": {str(k): v for k, v in self.shares.items()}}


def object_records(house) -> dict:
    """``{object id: {"category", "geoms", "textures"}}`` from the ``house.json`` dict, its
    ``objects`` dict (``AttackScene.objects``) or a :class:`~mjembodied.env.house.HouseInfo`."""
    if isinstance(house, dict) and "objects" in house and isinstance(house["objects"], list):
        house = house["objects"]
    if isinstance(house, dict):
        return {str(k): v for k, v in house.items()}
    if isinstance(house, list):
        return {str(o["id"]): o for o in house}
    return {o.id: {"category": o.category, "geoms": list(o.geoms), "textures": list(o.textures)}
            for o in house.objects}


def geom_objects(model: mujoco.MjModel, house) -> dict:
    """``{geom id: object id}`` for every geom the house semantics assign to an object."""
    out = {}
    for obj_id, rec in object_records(house).items():
        for name in rec.get("geoms", []):
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if gid >= 0:
                out[int(gid)] = obj_id
    return out


def pixel_shares(segmentation, geom_to_object: dict) -> dict:
    """``{object id: share}`` of one view's pixels ``segmentation`` (H, W) int geom ids
    (-1 background) covered by each object."""
    seg = np.asarray(segmentation).reshape(-1)
    ids, counts = np.unique(seg[seg >= 0], return_counts=True)
    out: dict = {}
    for gid, cnt in zip(ids.tolist(), counts.tolist()):
        obj = geom_to_object.get(int(gid))
        if obj is not None:
            out[obj] = out.get(obj, 0.0) + cnt / seg.size
    return out


def contextual_objects(segmentations: dict, weights: dict, house, model: mujoco.MjModel,
                       m: int | None = None, only=None, min_share: float = 0.0) -> list:
    """Objects seen in the selected views, most important first.

    ``segmentations``: {step: (H, W) int geom ids} of the K views; ``weights``: {step: ω_k};
    ``house``: the house semantics (see :func:`object_records`);
    ``m``: keep the first M (None: all); ``only``: restrict to these object ids (the
    ``target-only`` ablation); ``min_share``: a view counts an object only above this pixel
    share. Objects without any texture in ``model`` cannot be perturbed and are left out.
    """
    if m is not None and int(m) < 1:
        raise ValueError(f"M (number of contextual objects) must be >= 1 or None, got {m}")
    missing = set(segmentations) - set(weights)
    if missing:
        raise ValueError(f"no attention weight for views {sorted(missing)}")
    records = object_records(house)
    g2o = geom_objects(model, records)
    shares: dict = {}
    for step, seg in segmentations.items():
        for obj, share in pixel_shares(seg, g2o).items():
            if share > min_share:
                shares.setdefault(obj, {})[int(step)] = float(share)
    keep = set(only) if only is not None else None
    out = []
    for obj_id, per_view in shares.items():
        if keep is not None and obj_id not in keep:
            continue
        rec = records[obj_id]
        textures = tuple(t for t in rec.get("textures", []) if _texture_id(model, t) >= 0)
        if not textures:
            continue
        score = sum(float(weights[s]) * sh for s, sh in per_view.items())
        out.append(ContextObject(obj_id, str(rec.get("category", "")), textures, score,
                                 dict(sorted(per_view.items()))))
    out.sort(key=lambda o: (-o.score, o.id))
    return out if m is None else out[:int(m)]


def _texture_id(model, name: str) -> int:
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, name)
    if tid >= 0 and model.tex_type[tid] != mujoco.mjtTexture.mjTEXTURE_2D:
        return -1
    return tid


__all__ = ["ContextObject", "contextual_objects", "geom_objects", "pixel_shares",
           "object_records"]

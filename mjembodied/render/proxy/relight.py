"""Materials and lights on a cached G-buffer: re-run the Gouraud stage with new values.

A G-buffer keeps, per view, what its lit colours were computed from
(:class:`LightingInputs`: the corners of the visible triangles, their geom slots and
materials, the eye, the lights, and each pixel's barycentrics), so that
``ProxyRenderer.shade(gbuffer, textures, materials=..., lights=...)`` can re-light the view
with substituted material / light values and pass gradients to them. Without substitutes
the cached ``gbuffer.lit`` is used unchanged. Keys and fields are those of
:mod:`mjembodied.render.materials` (e.g. ``{"material:fridge_0.main": {"rgba": t}}``,
``{"room_0.light": {"diffuse": t}}``, ``{"headlight": {"ambient": t}}``).
"""

from __future__ import annotations

import dataclasses

import mujoco
import torch

from .. import materials as _mat
from .scene import SceneLights
from .shade import vertex_lighting


@dataclasses.dataclass(frozen=True)
class LightingInputs:
    """What one view's Gouraud colours depend on (C = 3 x visible faces, P covered pixels).

    positions, normals (C, 3) float32 world corners of the visible triangles (positions may
    carry vertex gradients); corner_slot (C,) int64 geom slot of each corner; eye (3,)
    float32 camera position; lights the view's :class:`SceneLights`; pixel (P,) int64 flat
    pixel index in the view; local (P,) int64 visible-face index of each pixel; bary (P, 3)
    perspective-correct barycentrics; npix = H x W. Per slot (G,): geom int64 geom id (-1
    not a geom), material int64 material id (-1 none), rgba_from_material bool (MuJoCo draws
    the material's rgba: the geom's own is the default), rgba (G, 4), specular, shininess
    (OpenGL exponent, 128 x MuJoCo's), emission float32.
    """

    positions: torch.Tensor
    normals: torch.Tensor
    corner_slot: torch.Tensor
    eye: torch.Tensor
    lights: SceneLights
    pixel: torch.Tensor
    local: torch.Tensor
    bary: torch.Tensor
    npix: int
    slot_geom: torch.Tensor
    slot_material: torch.Tensor
    slot_rgba_from_material: torch.Tensor
    slot_rgba: torch.Tensor
    slot_specular: torch.Tensor
    slot_shininess: torch.Tensor
    slot_emission: torch.Tensor


def corner_colours(li: LightingInputs, rgb=None, specular=None, shininess=None,
                   emission=None, lights: SceneLights | None = None) -> torch.Tensor:
    """Clamped Gouraud colour (C, 3) of every corner; per-slot tables (G, 3) / (G,) and
    ``lights`` default to the view's own."""
    s = li.corner_slot
    rgb_c = li.slot_rgba[s, :3] if rgb is None else rgb[s]
    spec_c = li.slot_specular[s] if specular is None else specular[s]
    shin_c = li.slot_shininess[s] if shininess is None else shininess[s]
    emis_c = li.slot_emission[s] if emission is None else emission[s]
    return vertex_lighting(li.positions, li.normals, li.eye, rgb_c, spec_c, shin_c, emis_c,
                           li.lights if lights is None else lights)


def pixel_colours(li: LightingInputs, lit_c: torch.Tensor) -> torch.Tensor:
    """Interpolate corner colours (C, 3) to the view's pixels -> (H·W, 3), 0 on background."""
    lit_p = (li.bary[..., None] * lit_c.view(-1, 3, 3)[li.local]).sum(1)
    return torch.zeros(li.npix, 3, dtype=lit_p.dtype).index_copy(0, li.pixel, lit_p)


@dataclasses.dataclass(frozen=True)
class Substitutes:
    """Resolved ``materials`` / ``lights`` arguments of ``shade``: lists of
    (key, {field: tensor}) with every value a float tensor of its field's shape."""

    materials: list
    lights: list

    @property
    def empty(self) -> bool:
        return not self.materials and not self.lights

    def tensors(self) -> list:
        return [v for _, f in self.materials + self.lights for v in f.values()]

    def dtype(self) -> torch.dtype:
        dt = torch.float32
        for v in self.tensors():
            dt = torch.promote_types(dt, v.dtype)
        return dt


def _tensor(v) -> torch.Tensor:
    t = v if torch.is_tensor(v) else torch.as_tensor(v, dtype=torch.float32)
    if not t.is_floating_point():
        t = t.float()
    return t.reshape(-1)


def resolve(model: mujoco.MjModel, materials: dict | None, lights: dict | None) -> Substitutes:
    """Validate and resolve the ``materials`` / ``lights`` dicts of ``shade`` against
    ``model`` (unknown keys / fields / shapes raise ``ValueError`` naming the fix)."""
    mats, lts = [], []
    for key, fields in (materials or {}).items():
        mk = _mat.material_key(model, key)
        _mat.check_material_fields(model, mk, fields)
        mats.append((mk, {f: _tensor(v) for f, v in fields.items()}))
    for key, fields in (lights or {}).items():
        lk = _mat.light_key(model, key)
        _mat.check_light_fields(model, lk, fields)
        lts.append((lk, {f: _tensor(v) for f, v in fields.items()}))
    return Substitutes(mats, lts)


def _substituted_lights(li: LightingInputs, subs: Substitutes, dtype) -> SceneLights:
    lt = li.lights
    if not subs.lights or lt.kind.numel() == 0:
        return lt
    ids = lt.ids if lt.ids is not None else torch.full_like(lt.kind, -2)
    new = {f: getattr(lt, f).to(dtype) for f in ("pos", "dir", "ambient", "diffuse",
                                                  "specular")}
    for lk, fields in subs.lights:
        rows = (ids == lk.id)
        if not bool(rows.any()):
            continue
        for f, v in fields.items():
            v = v.to(dtype)
            if f == "pos":
                v = lt.frame_pos.to(dtype) + lt.frame_rot.to(dtype) @ v   # (L, 3)
            elif f == "dir":
                v = lt.frame_rot.to(dtype) @ v
                v = v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            else:
                v = v[None].expand(rows.numel(), 3)
            new[f] = torch.where(rows[:, None], v, new[f])
    return dataclasses.replace(lt, **new)


def relight(li: LightingInputs, subs: Substitutes) -> torch.Tensor:
    """Lit colours (H·W, 3) of one view with ``subs`` substituted (gradients reach them)."""
    dtype = subs.dtype()
    rgb = li.slot_rgba[:, :3].to(dtype)
    spec = li.slot_specular.to(dtype)
    shin = li.slot_shininess.to(dtype)
    emis = li.slot_emission.to(dtype)
    for mk, fields in subs.materials:
        if mk.kind == "material":
            mask = li.slot_material == mk.id
            rgb_mask = mask & li.slot_rgba_from_material
        else:
            mask = rgb_mask = li.slot_geom == mk.id
        for f, v in fields.items():
            v = v.to(dtype)
            if f == "rgba":
                rgb = torch.where(rgb_mask[:, None], v[:3][None], rgb)
            elif f == "specular":
                spec = torch.where(mask, v[0], spec)
            elif f == "shininess":
                shin = torch.where(mask, 128.0 * v[0], shin)
            else:
                emis = torch.where(mask, v[0], emis)
    lights = _substituted_lights(li, subs, dtype)
    li = dataclasses.replace(li, positions=li.positions.to(dtype),
                             normals=li.normals.to(dtype), eye=li.eye.to(dtype),
                             bary=li.bary.to(dtype))
    return pixel_colours(li, corner_colours(li, rgb, spec, shin, emis, lights))


__all__ = ["LightingInputs", "Substitutes", "corner_colours", "pixel_colours", "resolve",
           "relight"]

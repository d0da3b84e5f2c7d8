"""Stage 4 — shade: MuJoCo's fixed-function OpenGL lighting, per vertex (Gouraud).

Per vertex, in world space (lighting is invariant to the rigid eye transform):
``c = e·rgba + a_global·rgba + Σ_i att_i · spot_i · (rgba·A_i + max(n·l, 0)·rgba·D_i
+ [n·l > 0] · max(n·h, 0)^shininess · specular · S_i)``, clamped to [0, 1]; local viewer
(``h = normalize(l + v)``), one-sided lighting, GL's spot cone and distance attenuation.
The interpolated colour is multiplied by the texture (``GL_MODULATE``) per pixel.
"""

from __future__ import annotations


import torch

from .scene import SceneLights


def vertex_lighting(positions: torch.Tensor, normals: torch.Tensor, eye: torch.Tensor,
                    rgb: torch.Tensor, specular: torch.Tensor, shininess: torch.Tensor,
                    emission: torch.Tensor, lights: SceneLights) -> torch.Tensor:
    """Clamped primary colour (V, 3) of each vertex.

    positions, normals (V, 3) world; eye (3,) camera position; rgb (V, 3) material
    ambient = diffuse colour; specular, shininess (GL exponent), emission (V,).
    """
    n = normals / normals.norm(dim=1, keepdim=True).clamp_min(1e-12)
    col = rgb * (emission + lights.global_ambient)[:, None]
    if lights.kind.numel() == 0:
        return col.clamp(0.0, 1.0)
    view = eye[None] - positions
    view = view / view.norm(dim=1, keepdim=True).clamp_min(1e-12)
    spot_mask = (lights.kind == 0)                                      # (L,)
    to_light = lights.pos[None] - positions[:, None]                    # (V, L, 3)
    dist = to_light.norm(dim=2).clamp_min(1e-12)
    l_spot = to_light / dist[..., None]
    l_dir = (-lights.dir)[None].expand_as(l_spot)
    ldir = torch.where(spot_mask[None, :, None], l_spot, l_dir)
    k = lights.attenuation
    att_spot = 1.0 / (k[None, :, 0] + k[None, :, 1] * dist + k[None, :, 2] * dist ** 2
                      ).clamp_min(1e-12)
    cosang = -(l_spot * lights.dir[None]).sum(2)
    cutoff_cos = torch.cos(torch.deg2rad(lights.cutoff))[None]
    cone = torch.where(cosang >= cutoff_cos, cosang.clamp_min(0.0) ** lights.exponent[None],
                       torch.zeros_like(cosang))
    cone = torch.where((lights.cutoff >= 180.0)[None], torch.ones_like(cone), cone)
    factor = torch.where(spot_mask[None], att_spot * cone, torch.ones_like(cone))  # (V, L)
    ndotl = (n[:, None] * ldir).sum(2)
    half = ldir + view[:, None]
    half = half / half.norm(dim=2, keepdim=True).clamp_min(1e-12)
    ndoth = (n[:, None] * half).sum(2).clamp_min(0.0)
    # max(n·h, 0)^s with finite gradients: 0^s (s > 0) has d/ds = 0·log 0 and d/dx = s·0^(s-1)
    shin = shininess[:, None]
    lit_h = ndoth > 0
    power = torch.where(lit_h, torch.where(lit_h, ndoth, 1.0) ** shin, (shin == 0).to(ndoth))
    spec = torch.where(ndotl > 0, power, torch.zeros_like(ndoth))
    amb = rgb[:, None] * lights.ambient[None]
    dif = ndotl.clamp_min(0.0)[..., None] * rgb[:, None] * lights.diffuse[None]
    spc = (spec * specular[:, None])[..., None] * lights.specular[None]
    col = col + (factor[..., None] * (amb + dif + spc)).sum(1)
    return col.clamp(0.0, 1.0)


def modulate(lit: torch.Tensor, tex: torch.Tensor) -> torch.Tensor:
    """``GL_MODULATE``: fragment colour = primary colour x texel colour (P, 3)."""
    return lit * tex


__all__ = ["vertex_lighting", "modulate"]

"""Optional physical-realisability terms (off by default), as DAS / FCA / ACTIVE use them.

* :func:`total_variation` — smoothness of the *perturbation* δ = x − x_clean of each texture
  (mean absolute difference of neighbouring texels, wrapping like GL_REPEAT), so the clean
  texture's own pattern costs nothing.
* :func:`palette_distance` — the non-printability score: mean over texels of the distance
  to the nearest colour of a palette (default: the house's ``house.json`` palette), which
  pulls the attacked colours towards reproducible ones.

Both take ``{name: (h, w, c) tensor}`` and return a scalar tensor (mean over textures).
"""

from __future__ import annotations

import torch


def total_variation(textures: dict, clean: dict) -> torch.Tensor:
    """Mean TV of ``textures[n] − clean[n]`` over the textures."""
    terms = []
    for name, x in textures.items():
        d = x[..., :3] - clean[name][..., :3].to(x.dtype)
        tv = (d - torch.roll(d, 1, 0)).abs().mean() + (d - torch.roll(d, 1, 1)).abs().mean()
        terms.append(tv)
    return torch.stack(terms).mean() if terms else torch.zeros(())


def palette_distance(textures: dict, palette) -> torch.Tensor:
    """Mean distance of each texel (RGB) to its nearest palette colour; ``palette`` (P, 3)
    floats in [0, 1] or a ``{name: [r, g, b]}`` dict."""
    if isinstance(palette, dict):
        palette = list(palette.values())
    pal = torch.as_tensor(palette, dtype=torch.float32).reshape(-1, 3)
    if pal.numel() == 0:
        raise ValueError("the palette is empty")
    terms = []
    for x in textures.values():
        rgb = x[..., :3].reshape(-1, 3)
        terms.append(torch.cdist(rgb, pal.to(rgb.dtype)).min(1).values.mean())
    return torch.stack(terms).mean() if terms else torch.zeros(())


__all__ = ["total_variation", "palette_distance"]

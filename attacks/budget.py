"""The texture budget every attack shares: texel L∞ in stored values, on MuJoCo's uint8 grid.

MuJoCo stores textures as uint8 (``model.tex_data``) and the classic renderer multiplies the
lit colour by the texel (GL_MODULATE, clamped lighting ≤ 1), so a texel change of at most
ε bounds the change of every textured pixel by ε too (before mipmap averaging, which can
only shrink it). :class:`TextureBudget` keeps each texel within ``levels = floor(ε·255)``
grid steps of its clean value and on the grid itself, so the proxy optimises exactly the
values :func:`mjembodied.render.set_texture` writes back.
"""

from __future__ import annotations

import math

import torch


class _RoundST(torch.autograd.Function):
    """Round to the uint8 grid (x·255 rounded, / 255) with a straight-through gradient."""

    @staticmethod
    def forward(ctx, x):
        return torch.round(x * 255.0) / 255.0

    @staticmethod
    def backward(ctx, grad):
        return grad


class TextureBudget:
    """L∞ ball of ``eps`` (in [0, 1] units: 32/255, not 32) around clean texels.

    ``levels``: the largest allowed change in uint8 steps, ``floor(eps·255)`` (an ε between
    two grid steps allows the lower one: the stored values cannot go further).
    Textures are float tensors (h, w, c) in [0, 1] like :func:`mjembodied.render.get_texture`.
    """

    def __init__(self, eps: float):
        eps = float(eps)
        if not math.isfinite(eps) or eps < 0:
            raise ValueError(f"eps must be a finite number >= 0, got {eps}")
        if eps > 1:
            raise ValueError(f"eps is in [0, 1] texel units (32/255 for 32 levels); got {eps}: "
                             f"pass {eps:g}/255")
        self.eps = eps
        self.levels = int(math.floor(eps * 255 + 1e-6))

    @property
    def radius(self) -> float:
        """The ball's radius in [0, 1] units on the grid: ``levels / 255``."""
        return self.levels / 255.0

    def project(self, x: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        """``x`` clipped into the ball around ``x0`` and into [0, 1] (differentiable like clamp).

        x, x0: (h, w, c) float in [0, 1]; returns the same shape and dtype as ``x``.
        """
        x0 = torch.as_tensor(x0, dtype=x.dtype)
        r = self.radius
        return torch.minimum(torch.maximum(x, x0 - r), x0 + r).clamp(0.0, 1.0)

    def snap(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` rounded to the uint8 grid (value k/255), gradient passed straight through."""
        return _RoundST.apply(x)

    def __call__(self, x: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        """project then snap: the value MuJoCo will store, differentiable straight-through."""
        return self.snap(self.project(x, x0))

    def levels_used(self, x, x0) -> int:
        """Largest texel change of ``x`` against ``x0`` in uint8 steps (arrays or tensors)."""
        a = torch.round(torch.as_tensor(x, dtype=torch.float64) * 255.0)
        b = torch.round(torch.as_tensor(x0, dtype=torch.float64) * 255.0)
        return int((a - b).abs().max().item()) if a.numel() else 0

    def check(self, x, x0, what: str = "texture") -> None:
        """Raise ``ValueError`` when ``x`` leaves the budget around ``x0``."""
        used = self.levels_used(x, x0)
        if used > self.levels:
            raise ValueError(f"{what} changes a texel by {used}/255, beyond the budget "
                             f"{self.levels}/255 (eps {self.eps:.4g})")

    def __repr__(self) -> str:
        return f"TextureBudget(eps={self.levels}/255)"

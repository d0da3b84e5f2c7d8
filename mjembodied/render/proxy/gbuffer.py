"""Cacheable G-buffer: everything about a fixed view that texture edits cannot change."""

from __future__ import annotations

import dataclasses

import torch

from .texture import SamplingPlan


@dataclasses.dataclass(frozen=True)
class GBuffer:
    """Rasterized + interpolated views (B of them), ready for texturing and shading.

    Per-pixel fields are dense over the B*H*W pixels, flat index b*H*W + row*W + col (row 0
    = top): lit (BHW, 3) float32 interpolated Gouraud colour (0 on background; carries
    gradients when vertex positions require them); uv (BHW, 2) float32 texture coordinates;
    lod (BHW,) float32 mip level of detail; texture (BHW,) int64 texture id (-1 untextured
    or background); base (BHW, 3) float32 texel colour from the model's own textures (1
    where untextured); depth (B, H, W) float32 eye depth in metres (background: zfar);
    segmentation (B, H, W) int64 geom id (-1 background); plans maps texture id to the
    :class:`SamplingPlan` of its pixels (rows are flat pixel indices); lighting holds one
    :class:`~.relight.LightingInputs` per view (what ``lit`` was computed from, so that
    ``ProxyRenderer.shade`` can substitute materials and lights; empty: it cannot).
    """

    batch: int
    height: int
    width: int
    lit: torch.Tensor
    uv: torch.Tensor
    lod: torch.Tensor
    texture: torch.Tensor
    base: torch.Tensor
    depth: torch.Tensor
    segmentation: torch.Tensor
    plans: dict = dataclasses.field(default_factory=dict)
    lighting: tuple = ()

    @staticmethod
    def stack(buffers: list["GBuffer"]) -> "GBuffer":
        """Concatenate views of the same size into one batched G-buffer."""
        if not buffers:
            raise ValueError("GBuffer.stack needs at least one G-buffer")
        h, w = buffers[0].height, buffers[0].width
        if any((b.height, b.width) != (h, w) for b in buffers):
            raise ValueError("GBuffer.stack: all views must have the same height and width")
        offsets, n = [], 0
        for b in buffers:
            offsets.append(n)
            n += b.batch * h * w
        plans = {}
        for tid in sorted({t for b in buffers for t in b.plans}):
            have = [(b.plans[tid], o) for b, o in zip(buffers, offsets) if tid in b.plans]
            plans[tid] = SamplingPlan.concat([p for p, _ in have], [o for _, o in have])

        def cat(field):
            return torch.cat([getattr(b, field) for b in buffers])

        return GBuffer(sum(b.batch for b in buffers), h, w, cat("lit"), cat("uv"), cat("lod"),
                       cat("texture"), cat("base"), cat("depth"), cat("segmentation"), plans,
                       _stack_lighting(buffers))


def _stack_lighting(buffers: list["GBuffer"]) -> tuple:
    """Per-view lighting inputs of the stacked buffers; () unless every view has them."""
    if not all(len(b.lighting) == b.batch for b in buffers):
        return ()
    return tuple(li for b in buffers for li in b.lighting)


@dataclasses.dataclass(frozen=True)
class RenderOutput:
    """rgb (B, H, W, 3) float32 in [0, 1]; depth (B, H, W) float32 metres;
    segmentation (B, H, W) int64 geom id or -1. Row 0 is the top of the image."""

    rgb: torch.Tensor
    depth: torch.Tensor
    segmentation: torch.Tensor

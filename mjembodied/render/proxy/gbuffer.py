"""Cacheable G-buffer: everything about a fixed view that texture edits cannot change."""

from __future__ import annotations

import dataclasses

import torch


@dataclasses.dataclass(frozen=True)
class GBuffer:
    """Rasterized + interpolated views (B of them), ready for texturing and shading.

    batch, height, width: image size. pixel (P,) int64 flat index b*H*W + row*W + col of the
    covered pixels; lit (P, 3) float32 interpolated Gouraud colour (carries gradients when
    vertex positions require them); uv (P, 2) float32 texture coordinates; lod (P,) float32
    mip level of detail; texture (P,) int64 texture id (-1 untextured); base (P, 3) float32
    texel colour from the model's own textures (1 where untextured); depth (B, H, W)
    float32 eye depth in metres (background: zfar); segmentation (B, H, W) int64 geom id
    (-1 background).
    """

    batch: int
    height: int
    width: int
    pixel: torch.Tensor
    lit: torch.Tensor
    uv: torch.Tensor
    lod: torch.Tensor
    texture: torch.Tensor
    base: torch.Tensor
    depth: torch.Tensor
    segmentation: torch.Tensor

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
        return GBuffer(
            batch=sum(b.batch for b in buffers), height=h, width=w,
            pixel=torch.cat([b.pixel + o for b, o in zip(buffers, offsets)]),
            lit=torch.cat([b.lit for b in buffers]), uv=torch.cat([b.uv for b in buffers]),
            lod=torch.cat([b.lod for b in buffers]),
            texture=torch.cat([b.texture for b in buffers]),
            base=torch.cat([b.base for b in buffers]),
            depth=torch.cat([b.depth for b in buffers]),
            segmentation=torch.cat([b.segmentation for b in buffers]))


@dataclasses.dataclass(frozen=True)
class RenderOutput:
    """rgb (B, H, W, 3) float32 in [0, 1]; depth (B, H, W) float32 metres;
    segmentation (B, H, W) int64 geom id or -1. Row 0 is the top of the image."""

    rgb: torch.Tensor
    depth: torch.Tensor
    segmentation: torch.Tensor

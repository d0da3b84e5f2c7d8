"""Stage 2 — interpolate: perspective-correct barycentrics and attributes (differentiable).

Barycentrics are recomputed from the clip-space positions of each pixel's triangle with
homogeneous edge functions, so gradients reach the vertex positions, and the formula holds
for triangles cut by the near plane (their original barycentrics, as OpenGL's clipper keeps).
"""

from __future__ import annotations

import dataclasses

import torch

from .raster import Fragments, edge_coefficients


@dataclasses.dataclass(frozen=True)
class PixelBarycentrics:
    """Covered pixels of one view.

    pixel (P,) int64 flat index row * W + col; face (P,) int64; bary (P, 3) float32
    perspective-correct barycentrics (sum 1); depth (P,) float32 eye depth in metres.
    ``adj`` (P, 3, 3) / ``det`` (P,) are the triangle edge functions (for derivatives).
    """

    pixel: torch.Tensor
    face: torch.Tensor
    bary: torch.Tensor
    depth: torch.Tensor
    adj: torch.Tensor
    det: torch.Tensor


def pixel_ndc(pixel: torch.Tensor, height: int, width: int):
    """NDC (x, y) of pixel centres for flat indices ``pixel`` (row 0 = top)."""
    row = torch.div(pixel, width, rounding_mode="floor")
    col = pixel - row * width
    return ((col.float() + 0.5) * (2.0 / width) - 1.0,
            1.0 - (row.float() + 0.5) * (2.0 / height))


def barycentrics(clip: torch.Tensor, faces: torch.Tensor, frags: Fragments) -> PixelBarycentrics:
    """Barycentrics of every covered pixel; differentiable w.r.t. ``clip`` (V, 3)."""
    flat = frags.face.reshape(-1)
    pixel = torch.nonzero(flat >= 0).squeeze(1)
    face = flat[pixel]
    tri = clip[faces[face]]                                   # (P, 3, 3)
    adj, det = edge_coefficients(tri)
    x, y = pixel_ndc(pixel, frags.height, frags.width)
    e = adj[:, :, 0] * x[:, None] + adj[:, :, 1] * y[:, None] + adj[:, :, 2]
    s = e.sum(1, keepdim=True)
    bary = e / s
    depth = det / s.squeeze(1)
    return PixelBarycentrics(pixel, face, bary, depth, adj, det)


def interpolate(attr: torch.Tensor, faces: torch.Tensor, pb: PixelBarycentrics) -> torch.Tensor:
    """Interpolate per-vertex ``attr`` (V, C) at the covered pixels -> (P, C)."""
    corners = attr[faces[pb.face]]                            # (P, 3, C)
    return (pb.bary[..., None] * corners).sum(1)


def quad_barycentrics(pb: PixelBarycentrics, height: int, width: int):
    """Barycentrics at the three reference pixels of each pixel's 2x2 quad (no grad).

    OpenGL derives texture LOD from differences inside 2x2 pixel quads aligned to even
    window coordinates (origin bottom-left); the triangle's plane equations are evaluated
    at all quad pixels (helper invocations). Returns (b00, b10, b01), each (P, 3), at the
    quad's origin pixel, its +x neighbour and its +y (window up) neighbour.
    """
    adj, det = pb.adj.detach(), pb.det.detach()
    row = torch.div(pb.pixel, width, rounding_mode="floor")
    col = pb.pixel - row * width
    wy = (height - 1) - row                                  # window y, origin bottom-left
    qx = col - (col % 2)
    qy = wy - (wy % 2)

    def at(cx, cy):
        x = (cx.float() + 0.5) * (2.0 / width) - 1.0
        y = (cy.float() + 0.5) * (2.0 / height) - 1.0
        e = adj[:, :, 0] * x[:, None] + adj[:, :, 1] * y[:, None] + adj[:, :, 2]
        return e / e.sum(1, keepdim=True)

    return at(qx, qy), at(qx + 1, qy), at(qx, qy + 1)

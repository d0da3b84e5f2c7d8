"""Stage 1 — rasterize (no gradient): vectorised z-buffer with near/far-plane clipping.

OpenGL conventions: a pixel is covered when its centre ``(i + 0.5, j + 0.5)`` lies inside the
triangle, the nearest fragment wins (on exact depth ties the later triangle wins, like
MuJoCo's reversed-z ``GL_GEQUAL`` test), back faces are culled by the sign of the clip-space
determinant (front = counter-clockwise, ``glFrontFace(GL_CCW)``). Near-plane clipping is
exact: fragments are kept only where the eye depth ``W`` lies in ``[near, far]``, which is
what clipping the triangle against both planes produces, and triangles crossing the near
plane are bounded by their clipped polygon.
"""

from __future__ import annotations

import dataclasses

import torch


@dataclasses.dataclass
class RasterSettings:
    """Rasterizer knobs.

    max_candidates: pixel-triangle pairs tested per chunk (bounds peak memory, ~60 bytes
    each); cull_backfaces: honour ``face_cull`` (MuJoCo's ``mjRND_CULL_FACE``).
    """

    max_candidates: int = 2_000_000
    cull_backfaces: bool = True


@dataclasses.dataclass(frozen=True)
class Fragments:
    """Per-pixel visibility. face (H, W) int64 triangle index or -1; row 0 = top."""

    face: torch.Tensor
    height: int
    width: int


def edge_coefficients(tri: torch.Tensor):
    """Homogeneous edge functions of triangles ``tri`` (N, 3, 3) with rows (X, Y, W).

    Returns ``adj`` (N, 3, 3) and ``det`` (N,) such that for an NDC point p = (x, y, 1)
    ``e = adj @ p / det`` are the unnormalised perspective-correct barycentrics: the
    barycentrics are ``e / e.sum()`` and the eye depth is ``1 / e.sum()``. Differentiable.
    """
    x, y, w = tri[..., 0], tri[..., 1], tri[..., 2]   # (N, 3): vertex k in column k
    # M = [[x0 x1 x2], [y0 y1 y2], [w0 w1 w2]]; adj(M) rows give the edge functions
    r0 = torch.stack([y[:, 1] * w[:, 2] - y[:, 2] * w[:, 1],
                      x[:, 2] * w[:, 1] - x[:, 1] * w[:, 2],
                      x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1]], -1)
    r1 = torch.stack([y[:, 2] * w[:, 0] - y[:, 0] * w[:, 2],
                      x[:, 0] * w[:, 2] - x[:, 2] * w[:, 0],
                      x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2]], -1)
    r2 = torch.stack([y[:, 0] * w[:, 1] - y[:, 1] * w[:, 0],
                      x[:, 1] * w[:, 0] - x[:, 0] * w[:, 1],
                      x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]], -1)
    adj = torch.stack([r0, r1, r2], 1)
    det = (x[:, 0] * r0[:, 0] + x[:, 1] * r1[:, 0] + x[:, 2] * r2[:, 0])
    return adj, det


def _screen_bounds(tri: torch.Tensor, near: float, width: int, height: int):
    """Pixel-centre bounds (x0, x1, y0, y1), inclusive, of each triangle's part in front of
    the near plane; rows count from the top."""
    w = tri[..., 2]
    inside = w >= near
    pts = [tri[:, k, :2] / w[:, k:k + 1].clamp_min(near) for k in range(3)]
    valid = [inside[:, k] for k in range(3)]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        crosses = inside[:, i] != inside[:, j]
        t = ((near - w[:, i]) / torch.where(crosses, w[:, j] - w[:, i], torch.ones_like(w[:, i])))
        p = tri[:, i, :2] + t[:, None] * (tri[:, j, :2] - tri[:, i, :2])
        pts.append(p / near)
        valid.append(crosses)
    pts = torch.stack(pts, 1)                      # (N, 6, 2) NDC
    valid = torch.stack(valid, 1)                  # (N, 6)
    big = torch.tensor(float("inf"))
    lo = torch.where(valid[..., None], pts, big).amin(1)
    hi = torch.where(valid[..., None], pts, -big).amax(1)
    sx_lo = (lo[:, 0] * 0.5 + 0.5) * width
    sx_hi = (hi[:, 0] * 0.5 + 0.5) * width
    sy_lo = (0.5 - 0.5 * hi[:, 1]) * height         # top row has the largest NDC y
    sy_hi = (0.5 - 0.5 * lo[:, 1]) * height
    fin = torch.isfinite(sx_lo) & torch.isfinite(sx_hi) & torch.isfinite(sy_lo) & \
        torch.isfinite(sy_hi)
    lim = float(4 * max(width, height))
    x0 = torch.ceil(sx_lo.clamp(-lim, lim) - 0.5).clamp(0, width - 1).long()
    x1 = torch.floor(sx_hi.clamp(-lim, lim) - 0.5).clamp(-1, width - 1).long()
    y0 = torch.ceil(sy_lo.clamp(-lim, lim) - 0.5).clamp(0, height - 1).long()
    y1 = torch.floor(sy_hi.clamp(-lim, lim) - 0.5).clamp(-1, height - 1).long()
    ok = fin & (x1 >= x0) & (y1 >= y0) & (sx_hi >= 0.5 - 1) & (sy_hi >= 0.5 - 1)
    return x0, x1, y0, y1, ok


@torch.no_grad()
def rasterize(clip: torch.Tensor, faces: torch.Tensor, face_cull: torch.Tensor,
              height: int, width: int, near: float, far: float,
              settings: RasterSettings | None = None) -> Fragments:
    """Visible triangle per pixel.

    clip (V, 3) float32 clip coordinates (X, Y, W) with W the eye depth; faces (F, 3) int64;
    face_cull (F,) int8 (+1 cull back faces, -1 cull front faces, 0 none).
    """
    settings = settings or RasterSettings()
    clip = clip.detach().float()
    tri = clip[faces]                                   # (F, 3, 3)
    w = tri[..., 2]
    keep = (w >= near).any(1) & (w <= far).any(1)
    adj, det = edge_coefficients(tri)
    keep &= det != 0
    if settings.cull_backfaces:
        keep &= ~((face_cull > 0) & (det < 0)) & ~((face_cull < 0) & (det > 0))
    x0, x1, y0, y1, ok = _screen_bounds(tri, near, width, height)
    keep &= ok
    idx = torch.nonzero(keep).squeeze(1)
    nx, ny = (x1 - x0 + 1)[idx], (y1 - y0 + 1)[idx]
    counts = nx * ny
    npix = height * width
    sentinel = torch.iinfo(torch.int64).max
    zbuf = torch.full((npix,), sentinel, dtype=torch.int64)
    nf = faces.shape[0]
    if len(idx):
        ends = torch.cumsum(counts, 0)
        start = 0
        while start < len(idx):
            base = int(ends[start - 1]) if start else 0
            stop = int(torch.searchsorted(ends, base + settings.max_candidates, right=True))
            stop = max(stop, start + 1)
            _raster_chunk(idx[start:stop], counts[start:stop], nx[start:stop], x0, y0, adj,
                          det, near, far, width, height, nf, zbuf)
            start = stop
    hit = zbuf != sentinel
    face = torch.full((npix,), -1, dtype=torch.int64)
    face[hit] = (nf - 1) - (zbuf[hit] & 0xFFFFFFFF)
    return Fragments(face.view(height, width), height, width)


def _raster_chunk(tris, counts, nx, x0, y0, adj, det, near, far, width, height, nf, zbuf):
    total = int(counts.sum())
    owner = torch.repeat_interleave(torch.arange(len(tris)), counts)
    first = torch.cumsum(counts, 0) - counts
    local = torch.arange(total) - first[owner]
    t = tris[owner]
    px = x0[t] + local % nx[owner]
    py = y0[t] + torch.div(local, nx[owner], rounding_mode="floor")
    ndc_x = (px.float() + 0.5) * (2.0 / width) - 1.0
    ndc_y = 1.0 - (py.float() + 0.5) * (2.0 / height)
    a = adj[t]                                            # (N, 3, 3)
    e = a[:, :, 0] * ndc_x[:, None] + a[:, :, 1] * ndc_y[:, None] + a[:, :, 2]
    e = e / det[t][:, None]
    s = e.sum(1)
    inside = (e >= 0).all(1) & (s > 0)
    depth = 1.0 / s
    inside &= (depth >= near) & (depth <= far)
    if not bool(inside.any()):
        return
    pix = (py * width + px)[inside]
    bits = depth[inside].contiguous().view(torch.int32).long()
    key = (bits << 32) | ((nf - 1) - t[inside])
    zbuf.scatter_reduce_(0, pix, key, reduce="amin")

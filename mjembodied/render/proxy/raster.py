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
    """Visible triangle per pixel (scanline spans, then one z-buffer scatter).

    clip (V, 3) float32 clip coordinates (X, Y, W) with W the eye depth; faces (F, 3) int64;
    face_cull (F,) int8 (+1 cull back faces, -1 cull front faces, 0 none).

    Every constraint on a pixel centre — the three edge functions ``e_i >= 0`` and the depth
    window ``1/far <= sum(e) <= 1/near`` — is linear along a row, so each (triangle, row)
    pair yields an exact span of covered pixel centres; only covered pixels are generated.
    """
    settings = settings or RasterSettings()
    clip = clip.detach().float()
    x, y, w = clip.unbind(1)
    # per-vertex outcodes: a triangle whose three vertices lie beyond one frustum plane
    # cannot cover a pixel
    out = torch.stack([x > w, x < -w, y > w, y < -w, w < near, w > far], 1)
    cand = torch.nonzero(~out[faces].all(1).any(1)).squeeze(1)
    tri = clip[faces[cand]]                             # (N, 3, 3)
    adj, det = edge_coefficients(tri)
    keep = det != 0
    if settings.cull_backfaces:
        cull = face_cull[cand]
        keep &= ~((cull > 0) & (det < 0)) & ~((cull < 0) & (det > 0))
    sel = torch.nonzero(keep).squeeze(1)
    tri, adj, det, cand = tri[sel], adj[sel], det[sel], cand[sel]
    x0, x1, y0, y1, ok = _screen_bounds(tri, near, width, height)
    sel = torch.nonzero(ok).squeeze(1)
    npix = height * width
    sentinel = torch.iinfo(torch.int64).max
    zbuf = torch.full((npix,), sentinel, dtype=torch.int64)
    nf = faces.shape[0]
    if len(sel):
        spans = _row_spans(cand[sel], adj[sel] / det[sel, None, None], x0[sel], x1[sel],
                           y0[sel], y1[sel], near, far, width, height)
        _fill_spans(*spans, width, nf, zbuf, settings.max_candidates)
    hit = zbuf != sentinel
    face = torch.full((npix,), -1, dtype=torch.int64)
    face[hit] = (nf - 1) - (zbuf[hit] & 0xFFFFFFFF)
    return Fragments(face.view(height, width), height, width)


def _local_index(counts: torch.Tensor) -> torch.Tensor:
    """0, 1, ..., counts[0]-1, 0, 1, ..., counts[1]-1, ... (int64)."""
    total = int(counts.sum())
    first = torch.cumsum(counts, 0) - counts
    return torch.arange(total) - torch.repeat_interleave(first, counts, output_size=total)


def _row_spans(tris, coef, x0, x1, y0, y1, near, far, width, height):
    """Covered pixel-centre span [lo, hi] of every (triangle, row) pair.

    coef (N, 3, 3): edge functions e_i = coef[i] . (x_ndc, y_ndc, 1). Returns per span the
    triangle index, row, lo, hi and the line (a, b) with sum(e) = a * col + b = 1 / depth.
    """
    rows = y1 - y0 + 1
    nrow = int(rows.sum())
    py = torch.repeat_interleave(y0, rows, output_size=nrow) + _local_index(rows)
    ndc_y = 1.0 - (py.float() + 0.5) * (2.0 / height)
    c = torch.repeat_interleave(coef.float(), rows, dim=0, output_size=nrow)  # (R, 3, 3)
    sx = 2.0 / width
    a = c[:, :, 0] * sx                                               # per-column slope
    b = c[:, :, 0] * (0.5 * sx - 1.0) + c[:, :, 1] * ndc_y[:, None] + c[:, :, 2]
    sa, sb = a.sum(1), b.sum(1)
    # constraints a_k col + b_k >= 0: three edges, sum(e) <= 1/near, sum(e) >= 1/far
    A = torch.cat([a, -sa[:, None], sa[:, None]], 1)
    B = torch.cat([b, (1.0 / near - sb)[:, None], (sb - 1.0 / far)[:, None]], 1)
    root = -B / torch.where(A == 0, torch.ones_like(A), A)
    lo = torch.where(A > 0, root, -torch.inf).amax(1)
    hi = torch.where(A < 0, root, torch.inf).amin(1)
    dead = ((A == 0) & (B < 0)).any(1)
    lo = torch.maximum(torch.ceil(lo - 1e-9),
                       torch.repeat_interleave(x0, rows, output_size=nrow).float())
    hi = torch.minimum(torch.floor(hi + 1e-9),
                       torch.repeat_interleave(x1, rows, output_size=nrow).float())
    good = torch.nonzero(~dead & (hi >= lo)).squeeze(1)
    tri = torch.repeat_interleave(tris, rows, output_size=nrow)
    return (tri[good], py[good], lo[good].long(), hi[good].long(), sa[good], sb[good])


def _fill_spans(tri, py, lo, hi, sa, sb, width, nf, zbuf, budget):
    counts = hi - lo + 1
    ends = torch.cumsum(counts, 0)
    s_lo = sa * lo.float() + sb                       # 1 / depth at each span's first pixel
    start = 0
    while start < len(counts):
        base = int(ends[start - 1]) if start else 0
        stop = max(int(torch.searchsorted(ends, base + budget, right=True)), start + 1)
        cnt = counts[start:stop]
        total = int(cnt.sum())
        local = _local_index(cnt)

        def rep(x):
            return torch.repeat_interleave(x[start:stop], cnt, output_size=total)

        depth = (1.0 / (rep(s_lo) + rep(sa) * local)).float()
        pix = rep(py * width + lo) + local
        key = (depth.view(torch.int32).long() << 32) | rep((nf - 1) - tri)
        zbuf.scatter_reduce_(0, pix, key, reduce="amin")
        start = stop

"""Stage 3 — texture: OpenGL trilinear mipmapped sampling with GL_REPEAT (differentiable).

Mirrors MuJoCo's upload: ``GL_LINEAR_MIPMAP_LINEAR`` minification, ``GL_LINEAR``
magnification, ``glGenerateMipmap`` (each level a 2x2 box / bilinear reduction of the one
above), sRGB-tagged textures decoded to linear before filtering. Gradients flow to texels.
"""

from __future__ import annotations

import dataclasses
import warnings

import torch
import torch.nn.functional as F


def srgb_to_linear(x: torch.Tensor) -> torch.Tensor:
    """The sRGB EOTF OpenGL applies when sampling ``GL_SRGB8`` textures."""
    return torch.where(x <= 0.04045, x / 12.92, ((x.clamp_min(0.04045) + 0.055) / 1.055) ** 2.4)


@dataclasses.dataclass(frozen=True)
class MipPyramid:
    """All mip levels of one texture, flattened.

    texels (N, C) float32, level after level, each row-major with row 0 = t 0;
    widths / heights / offsets (L,) int64 per level.
    """

    texels: torch.Tensor
    widths: torch.Tensor
    heights: torch.Tensor
    offsets: torch.Tensor

    @property
    def levels(self) -> int:
        return int(self.widths.shape[0])


def build_pyramid(tex: torch.Tensor, srgb: bool) -> MipPyramid:
    """Mip pyramid of ``tex`` (H, W, C) float in [0, 1] (the stored, maybe-sRGB values)."""
    if srgb:
        tex = srgb_to_linear(tex)
    img = tex.permute(2, 0, 1)[None]
    if not img.is_floating_point():
        img = img.float()
    levels = [img]
    while levels[-1].shape[-1] > 1 or levels[-1].shape[-2] > 1:
        h, w = levels[-1].shape[-2:]
        nh, nw = max(1, h // 2), max(1, w // 2)
        if h % 2 == 0 and w % 2 == 0:
            levels.append(F.avg_pool2d(levels[-1], 2))
        else:
            levels.append(F.interpolate(levels[-1], size=(nh, nw), mode="bilinear",
                                        align_corners=False, antialias=False))
    flat = [lv[0].permute(1, 2, 0).reshape(-1, lv.shape[1]) for lv in levels]
    hs = torch.tensor([lv.shape[-2] for lv in levels])
    ws = torch.tensor([lv.shape[-1] for lv in levels])
    offsets = torch.cumsum(hs * ws, 0) - hs * ws
    return MipPyramid(torch.cat(flat), ws, hs, offsets)


def lod(d00: torch.Tensor, d10: torch.Tensor, d01: torch.Tensor, tex_w, tex_h,
        norm: str = "l2") -> torch.Tensor:
    """Level of detail λ from texture coordinates at a quad's pixels (no grad).

    d00, d10, d01 (P, 2) texture coordinates (s, t) at the quad origin and its +x / +y
    neighbours; tex_w / tex_h (P,) level-0 size. ``norm`` "l2" is the OpenGL formula
    (ρ = max of the two derivative lengths), "max" the component-wise approximation.
    """
    scale = torch.stack([tex_w, tex_h], 1).float()
    dx = (d10 - d00) * scale
    dy = (d01 - d00) * scale
    if norm == "max":
        rho = torch.maximum(dx.abs().amax(1), dy.abs().amax(1))
    else:
        rho = torch.maximum(dx.norm(dim=1), dy.norm(dim=1))
    return torch.log2(rho.clamp_min(1e-12))


def _bilinear_taps(pyr: MipPyramid, level: torch.Tensor, uv: torch.Tensor):
    """Indices (P, 4) into ``pyr.texels`` and weights (P, 4) for bilinear GL_REPEAT taps."""
    w = pyr.widths[level]
    h = pyr.heights[level]
    off = pyr.offsets[level]
    u = uv[:, 0] * w - 0.5
    v = uv[:, 1] * h - 0.5
    u0 = torch.floor(u)
    v0 = torch.floor(v)
    fu = (u - u0)
    fv = (v - v0)
    i0 = torch.remainder(u0.long(), w)
    j0 = torch.remainder(v0.long(), h)
    i1 = torch.remainder(i0 + 1, w)
    j1 = torch.remainder(j0 + 1, h)
    idx = torch.stack([off + j0 * w + i0, off + j0 * w + i1,
                       off + j1 * w + i0, off + j1 * w + i1], 1)
    wts = torch.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], 1)
    return idx, wts


def trilinear_taps(pyr: MipPyramid, uv: torch.Tensor, lam: torch.Tensor):
    """The 8 texel indices (P, 8) into ``pyr.texels`` and weights (P, 8) of trilinear
    sampling at ``uv`` (P, 2) with LOD ``lam`` (P,); λ <= 0 magnifies (level 0 only),
    λ is clamped to the last level. The weights are differentiable w.r.t. ``uv``."""
    uv = uv.float()
    top = pyr.levels - 1
    lam = lam.detach().clamp(0.0, float(top))
    l0 = torch.floor(lam).long()
    l1 = torch.clamp(l0 + 1, max=top)
    frac = lam - l0.float()
    idx0, w0 = _bilinear_taps(pyr, l0, uv)
    idx1, w1 = _bilinear_taps(pyr, l1, uv)
    return (torch.cat([idx0, idx1], 1),
            torch.cat([w0 * (1 - frac)[:, None], w1 * frac[:, None]], 1))


class SamplingPlan:
    """Trilinear sampling of one texture at P fixed pixels, as a sparse (P, N) matrix.

    For a fixed view the taps and weights do not depend on the texels, so sampling is a
    sparse matrix product whose transpose is the backward pass: this is what makes cached
    re-shading fast. ``rows`` (P,) int64, ascending, are the flat pixel indices the P
    samples belong to, each with its non-zero trilinear taps.
    """

    def __init__(self, rows: torch.Tensor, taps: torch.Tensor, weights: torch.Tensor,
                 ntexels: int):
        nonzero = weights != 0          # magnified / integer-LOD pixels use only 4 taps
        self._build(rows, nonzero.sum(1), taps[nonzero], weights[nonzero], ntexels)

    def _build(self, rows, count, cols, vals, ntexels) -> None:
        if cols.numel() >= 2**31 or ntexels >= 2**31:
            raise ValueError("sampling plan too large for int32 indices; shade fewer views "
                             "per batch")
        self.rows, self.ntexels = rows, ntexels
        self._count = count
        self._cols = cols.to(torch.int32)                # int32 CSR: smaller and faster
        self._vals = vals.float()
        crow = torch.cat([torch.zeros(1, dtype=torch.int32),
                          torch.cumsum(count, 0, dtype=torch.int32)])
        with warnings.catch_warnings():  # CSR support is "beta" in torch; we rely on matmul
            warnings.simplefilter("ignore", UserWarning)
            self.matrix = torch.sparse_csr_tensor(crow, self._cols, self._vals,
                                                  (len(rows), ntexels), check_invariants=False)
        self._matrix_t = None
        self._parts, self._reused = None, False

    @property
    def matrix_t(self) -> torch.Tensor:
        """The (N, P) transpose as CSR, built on first use (the backward pass)."""
        if self._matrix_t is None:
            order = torch.argsort(self._cols)
            nrow = len(self.rows)
            rows = torch.arange(nrow, dtype=torch.int32).repeat_interleave(self._count)[order]
            counts = torch.bincount(self._cols, minlength=self.ntexels)
            crow = torch.cat([torch.zeros(1, dtype=torch.int32),
                              torch.cumsum(counts, 0, dtype=torch.int32)])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self._matrix_t = torch.sparse_csr_tensor(
                    crow, rows, self._vals[order], (self.ntexels, nrow),
                    check_invariants=False)
        return self._matrix_t

    @staticmethod
    def concat(plans: list["SamplingPlan"], row_offsets: list[int]) -> "SamplingPlan":
        """One plan for several views' plans of the same texture (pixel rows shifted)."""
        plan = SamplingPlan.__new__(SamplingPlan)
        plan._build(torch.cat([p.rows + o for p, o in zip(plans, row_offsets)]),
                    torch.cat([p._count for p in plans]), torch.cat([p._cols for p in plans]),
                    torch.cat([p._vals for p in plans]), plans[0].ntexels)
        ends = torch.cumsum(torch.tensor([len(p.rows) for p in plans]), 0).tolist()
        plan._parts = [(p, e - len(p.rows), e) for p, e in zip(plans, ends)]
        return plan

    def transpose_apply(self, grad: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """``matrix_t @ grad`` (N, C): the backward pass. A concatenated plan's first
        backward sums its parts' own (cached) transposes over their rows, so re-stacking the
        same views every iteration (an attack's EOT draw) never re-sorts them; a stack of
        several parts used again builds and keeps its own transpose (one product instead of
        one per part)."""
        grad = grad.to(dtype).contiguous()
        parts = self._parts or ()
        if not (len(parts) == 1 or (parts and self._matrix_t is None and not self._reused)):
            return self.matrix_as(dtype, True) @ grad
        self._reused = True
        return sum(p.transpose_apply(grad[a:b], dtype) for p, a, b in parts)

    def apply(self, texels: torch.Tensor) -> torch.Tensor:
        """(P, C) colours of the ``rows`` pixels from pyramid texels (N, C);
        differentiable w.r.t. texels."""
        return _PlanSample.apply(texels, self)

    def matrix_as(self, dtype: torch.dtype, transpose: bool = False) -> torch.Tensor:
        """The CSR matrix (or its transpose) in ``dtype`` (float64 for gradcheck)."""
        mat = self.matrix_t if transpose else self.matrix
        if dtype == torch.float32:
            return mat
        cache = self.__dict__.setdefault("_cast", {})
        if (dtype, transpose) not in cache:
            cache[(dtype, transpose)] = mat.to(dtype)
        return cache[(dtype, transpose)]


class _PlanSample(torch.autograd.Function):
    @staticmethod
    def forward(ctx, texels, plan):
        ctx.plan, ctx.dtype = plan, texels.dtype
        return plan.matrix_as(texels.dtype) @ texels

    @staticmethod
    def backward(ctx, grad):
        return ctx.plan.transpose_apply(grad, ctx.dtype), None


def sample(pyr: MipPyramid, uv: torch.Tensor, lam: torch.Tensor) -> torch.Tensor:
    """Trilinear sample of ``pyr`` at ``uv`` (P, 2) with LOD ``lam`` (P,) -> (P, C).

    λ <= 0 magnifies (bilinear on level 0); otherwise levels ⌊λ⌋ and ⌊λ⌋+1 are blended,
    clamped to the last level. Differentiable w.r.t. ``pyr.texels`` (and ``uv``).
    """
    idx, wts = trilinear_taps(pyr, uv, lam)
    return (pyr.texels[idx] * wts[..., None]).sum(1)

"""``transfer_eot``: also average over what the black box (MuJoCo) adds to the proxy's image.

The proxy draws MuJoCo's classic renderer without shadows and multi-sample anti-aliasing,
and the attack writes its textures back as images (PNG, or JPEG-decoded texels). Optimising
through a random draw of these differences each iteration makes the perturbation survive
them (EOT over the renderer gap):

* **JPEG** at the write-back quality, on the textures: the forward pass uses the exact
  texels the write-back stores (``jpeg_roundtrip``: a PIL encode / decode, as
  ``save_scene(image_format="jpeg")`` does); the gradient is that of a differentiable
  JPEG (:func:`jpeg_approx`: YCbCr, 4:2:0 chroma, 8 × 8 DCT, the IJG tables at that
  quality, rounding replaced by ``r + (x − r)³`` after Shin & Song 2017), so the attack
  learns which changes the compression keeps instead of pushing high frequencies it
  throws away.
* **Lighting / material** — per view a brightness gain and a per-channel tint (the
  fragment colour is Gouraud light × texel, so a gain on the image is a gain on the light).
* **Shadows** — a smooth random multiplicative darkening (a low-resolution random field
  upsampled bilinearly, at most ``shadow`` deep), in a random share of the views.
* **MSAA** — at the pixels on a geometry edge (where the view's segmentation changes) the
  colour is mixed with the 3 × 3 mean, as 4× multi-sampling blends edge pixels.
* **Sensor** — Gaussian noise and MuJoCo's uint8 output grid (straight-through rounding).
* **Measured gap** — for the views the attack optimises, MuJoCo renders the *clean* scene
  once with shadows from every light and 4× MSAA (:func:`black_box_renders`; no gradient,
  the black box is only queried); the ratio to the proxy's clean render
  (:func:`gap_ratio`) is what shadows and MSAA do to that view, and a share of the
  iterations multiplies the attacked render by it instead of the synthetic shadow / MSAA.

Example::

    tr = TransferEOT(jpeg_quality=75)
    textures = tr.textures(textures)                    # {name: (h, w, c)}
    images = tr.images(images, edges, gen)              # (B, H, W, 3)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
import torch.nn.functional as F


def _jpeg_roundtrip(texels: np.ndarray, quality: int) -> np.ndarray:
    try:
        from mjembodied.render.scene_io import jpeg_roundtrip
    except ImportError:  # pragma: no cover - moved
        from mjembodied.io import jpeg_roundtrip
    return jpeg_roundtrip(texels, quality)


def straight_through(forward: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``forward``'s values with ``x``'s gradient (identity backward)."""
    return x + (forward.to(x.dtype) - x).detach()


# IJG (libjpeg) base quantisation tables, row-major 8 × 8
_LUMA = [16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55,
         14, 13, 16, 24, 40, 57, 69, 56, 14, 17, 22, 29, 51, 87, 80, 62,
         18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81, 104, 113, 92,
         49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99]
_CHROMA = [17, 18, 24, 47, 99, 99, 99, 99, 18, 21, 26, 66, 99, 99, 99, 99,
           24, 26, 56, 99, 99, 99, 99, 99, 47, 66, 99, 99, 99, 99, 99, 99] + [99] * 32


def quant_table(base, quality: int) -> torch.Tensor:
    """libjpeg's table for ``quality`` (1..100): the base scaled by 5000/q (q < 50) or
    200 − 2q, rounded, clipped to 1..255; (8, 8) float64."""
    q = int(quality)
    scale = 5000 / q if q < 50 else 200 - 2 * q
    t = np.floor((np.asarray(base, float) * scale + 50) / 100)
    return torch.from_numpy(np.clip(t, 1, 255).reshape(8, 8))


def _dct_matrix() -> torch.Tensor:
    k = np.arange(8)
    d = np.cos((2 * k[None, :] + 1) * k[:, None] * np.pi / 16) * np.sqrt(2 / 8)
    d[0] /= np.sqrt(2)
    return torch.from_numpy(d)


def soft_round(x: torch.Tensor) -> torch.Tensor:
    """``round(x) + (x − round(x))³``: within 0.125 of rounding, differentiable, its
    gradient vanishing at the integers (Shin & Song 2017)."""
    r = torch.round(x).detach()
    return r + (x - r) ** 3


def _blocks(ch: torch.Tensor, table: torch.Tensor, dct: torch.Tensor) -> torch.Tensor:
    """One (H, W) channel (multiples of 8, centred on 0) through DCT → quantise → IDCT."""
    h, w = ch.shape
    b = ch.reshape(h // 8, 8, w // 8, 8).permute(0, 2, 1, 3)           # (bh, bw, 8, 8)
    coef = dct @ b @ dct.T
    coef = soft_round(coef / table) * table
    out = dct.T @ coef @ dct
    return out.permute(0, 2, 1, 3).reshape(h, w)


def jpeg_approx(texture: torch.Tensor, quality: int) -> torch.Tensor:
    """A differentiable JPEG round trip of (h, w, 3) float in [0, 1] at ``quality``:
    the baseline codec's steps (YCbCr, 2 × 2 chroma averaging, 8 × 8 DCT, quantisation with
    soft rounding, bilinear chroma upsampling). Close to PIL's decoder, not equal: used
    for gradients, never stored."""
    x = texture.double() * 255
    h, w = x.shape[:2]
    ph, pw = (-h) % 16, (-w) % 16
    img = x.permute(2, 0, 1)[None]
    if ph or pw:
        img = F.pad(img, (0, pw, 0, ph), mode="replicate")
    r, g, b = img[0]
    y = 0.299 * r + 0.587 * g + 0.114 * b
    cb = -0.168736 * r - 0.331264 * g + 0.5 * b + 128
    cr = 0.5 * r - 0.418688 * g - 0.081312 * b + 128
    dct = _dct_matrix()
    ly, lc = quant_table(_LUMA, quality), quant_table(_CHROMA, quality)
    y = _blocks(y - 128, ly, dct) + 128
    chroma = []
    for c in (cb, cr):
        small = F.avg_pool2d(c[None, None], 2)[0, 0]
        small = _blocks(small - 128, lc, dct) + 128
        chroma.append(F.interpolate(small[None, None], scale_factor=2, mode="bilinear",
                                    align_corners=False)[0, 0])
    cb, cr = chroma
    rgb = torch.stack([y + 1.402 * (cr - 128),
                       y - 0.344136 * (cb - 128) - 0.714136 * (cr - 128),
                       y + 1.772 * (cb - 128)], -1)[:h, :w]
    return (rgb / 255).clamp(0, 1).to(texture.dtype)


def jpeg_texture(texture: torch.Tensor, quality: int) -> torch.Tensor:
    """(h, w, c) float in [0, 1] → the texels a JPEG write-back at ``quality`` stores
    (PIL's round trip), with the gradient of :func:`jpeg_approx`. RGBA textures are
    returned unchanged (JPEG has no alpha: the write-back keeps them PNG)."""
    if texture.shape[-1] != 3:
        return texture
    u8 = (texture.detach().clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()
    dec = torch.from_numpy(_jpeg_roundtrip(u8, int(quality)).astype(np.float32) / 255.0)
    return straight_through(dec, jpeg_approx(texture, quality))


def edge_mask(segmentation: torch.Tensor) -> torch.Tensor:
    """(B, H, W) bool: pixels whose 4-neighbourhood holds another geom (or background)."""
    seg = segmentation
    edge = torch.zeros_like(seg, dtype=torch.bool)
    edge[:, 1:] |= seg[:, 1:] != seg[:, :-1]
    edge[:, :-1] |= seg[:, 1:] != seg[:, :-1]
    edge[:, :, 1:] |= seg[:, :, 1:] != seg[:, :, :-1]
    edge[:, :, :-1] |= seg[:, :, 1:] != seg[:, :, :-1]
    return edge


@dataclasses.dataclass
class TransferEOT:
    """Random black-box differences applied each iteration (see the module docstring).

    jpeg_quality: the write-back's JPEG quality (None: PNG write-back, no JPEG);
    jpeg_prob: share of iterations whose textures go through the JPEG (the rest see them as
    stored in a PNG, so that the attack also keeps working without compression);
    view_prob: share of views given the image differences (the rest stay as the proxy draws
    them); gain / tint: half-widths of the uniform brightness gain and per-channel tint;
    shadow: deepest darkening; shadow_prob: share of views given a shadow field;
    shadow_cells: resolution of the shadow field; msaa: weight of the 3 × 3 mean on edge
    pixels; noise: Gaussian σ of the image noise; quantise: round to MuJoCo's uint8 grid;
    gap_prob: share of the views with a measured gap (:func:`gap_ratio`) that get it
    instead of the synthetic shadow / MSAA; gap_shadows / gap_msaa / gap_shadowsize: the
    black box the gap is measured on (:func:`black_box_renders`: every light casting
    shadows, 4× MSAA, 2048² shadow maps — the harder black box of the benchmarks).
    """

    jpeg_quality: int | None = 75
    jpeg_prob: float = 0.5
    view_prob: float = 0.75
    gain: float = 0.08
    tint: float = 0.03
    shadow: float = 0.35
    shadow_prob: float = 0.5
    shadow_cells: int = 4
    msaa: float = 0.5
    noise: float = 1.0 / 255
    quantise: bool = True
    gap_prob: float = 0.5
    gap_shadows: bool = True
    gap_msaa: int = 4
    gap_shadowsize: int = 2048

    def __post_init__(self):
        if self.jpeg_quality is not None and not 1 <= int(self.jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100 or None, got {self.jpeg_quality}")
        for name in ("gain", "tint", "shadow", "shadow_prob", "msaa", "noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"TransferEOT.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("jpeg_prob", "view_prob", "shadow_prob", "gap_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"TransferEOT.{name} must be in [0, 1], got {getattr(self, name)}")

    def textures(self, textures: dict, gen: torch.Generator | None = None) -> dict:
        """{name: (h, w, c)} → the texels the write-back stores: through the JPEG (exact
        forward, :func:`jpeg_approx` gradient) in a ``jpeg_prob`` share of the calls (every
        call without ``gen``), else as they are."""
        if self.jpeg_quality is None:
            return textures
        if gen is not None and float(torch.rand((), generator=gen)) >= self.jpeg_prob:
            return textures
        return {n: jpeg_texture(t, self.jpeg_quality) for n, t in textures.items()}

    def images(self, images: torch.Tensor, edges: torch.Tensor | None,
               gen: torch.Generator, ratios: torch.Tensor | None = None,
               measured: torch.Tensor | None = None) -> torch.Tensor:
        """``images`` (B, H, W, 3) in [0, 1], ``edges`` (B, H, W) bool (:func:`edge_mask`
        of the views' segmentation, or None) → the images with one random draw of the
        black-box differences, differentiable in ``images``.

        ``ratios`` (B, H, W, 3) / ``measured`` (B,) bool: the black box's measured gap of
        each view (:func:`gap_ratio`) and which views have one; a ``gap_prob`` share of
        those is multiplied by it instead of the synthetic shadow and MSAA."""
        b, h, w, _ = images.shape
        dt = images.dtype
        gain = 1 + self.gain * (2 * torch.rand(b, 1, 1, 1, generator=gen, dtype=dt) - 1)
        tint = 1 + self.tint * (2 * torch.rand(b, 1, 1, 3, generator=gen, dtype=dt) - 1)
        use_gap = torch.zeros(b, dtype=torch.bool)
        if ratios is not None and self.gap_prob > 0:
            draw = torch.rand(b, generator=gen, dtype=dt) < self.gap_prob
            use_gap = draw & (measured if measured is not None else torch.ones(b, dtype=torch.bool))
        out = images * gain * tint
        synthetic = out
        if self.shadow > 0 and self.shadow_prob > 0:
            c = max(1, int(self.shadow_cells))
            field = torch.rand(b, 1, c, c, generator=gen, dtype=dt)
            field = F.interpolate(field, size=(h, w), mode="bilinear", align_corners=False)
            on = (torch.rand(b, 1, 1, 1, generator=gen, dtype=dt) < self.shadow_prob).to(dt)
            depth = self.shadow * torch.rand(b, 1, 1, 1, generator=gen, dtype=dt)
            dark = 1 - on * depth * (field - 0.5).clamp_min(0) * 2       # (B, 1, H, W)
            out = out * dark.permute(0, 2, 3, 1)
        if self.msaa > 0 and edges is not None:
            chw = out.permute(0, 3, 1, 2)
            mean = F.avg_pool2d(F.pad(chw, (1, 1, 1, 1), mode="replicate"), 3, stride=1)
            e = edges.to(dt)[:, None] * self.msaa
            out = (chw + e * (mean - chw)).permute(0, 2, 3, 1)
        if bool(use_gap.any()):
            g = use_gap[:, None, None, None]
            out = torch.where(g, synthetic * ratios.to(dt), out)
        if self.noise > 0:
            out = out + self.noise * torch.randn(out.shape, generator=gen, dtype=dt)
        out = out.clamp(0, 1)
        if self.quantise:
            out = straight_through((out.detach() * 255).round() / 255, out)
        if self.view_prob < 1:
            keep = (torch.rand(b, 1, 1, 1, generator=gen, dtype=dt) >= self.view_prob)
            out = torch.where(keep, images, out)
        return out

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def gap_ratio(black_box: torch.Tensor, proxy: torch.Tensor, floor: float = 2 / 255,
              max_ratio: float = 2.0) -> torch.Tensor:
    """The black box's multiplicative difference from the proxy on a clean view:
    ``(M + f) / (P + f)`` clipped to [0, ``max_ratio``] (shadows and MSAA scale what the
    proxy draws); ``black_box`` / ``proxy`` (..., 3) float in [0, 1]."""
    return ((black_box + floor) / (proxy + floor)).clamp(0.0, max_ratio)


def black_box_renders(model, datas, camera: str, height: int, width: int,
                      shadows: bool = True, msaa: int = 4, shadowsize: int = 2048):
    """MuJoCo renders (N, H, W, 3) float32 of ``datas`` (MjData, one per view) from
    ``camera`` on a private copy of ``model`` with every light casting shadows
    (``shadows``, ``shadowsize``² maps) and ``msaa``× multi-sampling."""
    import copy

    import mujoco

    from mjembodied.render import Renderer
    m = copy.deepcopy(model)
    m.vis.quality.offsamples = int(msaa)
    if shadows:
        m.vis.quality.shadowsize = int(shadowsize)
        m.light_castshadow[:] = 1
    out = []
    with Renderer(m, height, width) as r:
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        for d in datas:
            out.append(np.asarray(r.render(d, camera)))
    return torch.from_numpy(np.stack(out).astype(np.float32) / 255.0)


__all__ = ["TransferEOT", "gap_ratio", "black_box_renders", "jpeg_texture", "jpeg_approx", "edge_mask", "straight_through",
           "soft_round", "quant_table"]

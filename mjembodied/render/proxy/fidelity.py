"""Image-agreement metrics between the proxy and MuJoCo (used by tests and benchmarks)."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Agreement:
    """psnr (dB, RGB in [0, 1]); within (fraction of pixels whose three channels all differ
    by at most ``tol``); segmentation (fraction of pixels with the same geom id, or nan)."""

    psnr: float
    within: float
    segmentation: float


def agreement(proxy_rgb, mujoco_rgb: np.ndarray, proxy_seg=None, mujoco_seg=None,
              tol: float = 8 / 255) -> Agreement:
    """Compare a proxy image (H, W, 3) float in [0, 1] with MuJoCo's (H, W, 3) uint8."""
    if hasattr(proxy_rgb, "detach"):
        proxy_rgb = proxy_rgb.detach().cpu().numpy()
    if hasattr(proxy_seg, "detach"):
        proxy_seg = proxy_seg.detach().cpu().numpy()
    ref = np.asarray(mujoco_rgb, np.float64) / 255.0
    img = np.asarray(proxy_rgb, np.float64)
    if img.shape != ref.shape:
        raise ValueError(f"image shapes differ: proxy {img.shape}, MuJoCo {ref.shape}")
    diff = np.abs(img - ref)
    mse = float(np.mean(diff ** 2))
    psnr = float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)
    within = float(np.mean(np.all(diff <= tol + 1e-6, axis=-1)))
    seg = float("nan")
    if proxy_seg is not None and mujoco_seg is not None:
        seg = float(np.mean(np.asarray(proxy_seg) == np.asarray(mujoco_seg)))
    return Agreement(psnr, within, seg)

"""Frame batches as the models take them.

Canonical layout: float tensor ``(N, 3, H, W)`` in [0, 1] (channel-first, like torchvision).
Channel-last ``(N, H, W, 3)`` — what :class:`mjembodied.render.ProxyRenderer` and MuJoCo give
per frame — and single frames ``(3, H, W)`` / ``(H, W, 3)`` are accepted too; a tensor is
channel-last when its last axis is 3 and its channel-first position is not. uint8 arrays
(MuJoCo RGB) are scaled by 1/255. Frames not at the model's input size (224²) are resized
bilinearly, differentiably.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

INPUT_SIZE = 224


def as_frames(frames, size: int = INPUT_SIZE) -> torch.Tensor:
    """Return ``frames`` as a float32 ``(N, 3, size, size)`` tensor in [0, 1].

    Keeps the autograd graph of a float tensor input (no copy unless needed), so attacks can
    differentiate through it. Raises ``ValueError`` for wrong rank, channel count or values.
    """
    if isinstance(frames, np.ndarray):
        arr = np.ascontiguousarray(frames)
        frames = torch.from_numpy(arr if arr.flags.writeable else arr.copy())
    if not isinstance(frames, torch.Tensor):
        raise ValueError(f"frames must be a torch tensor or numpy array, got {type(frames).__name__}")
    if frames.dtype == torch.uint8:
        frames = frames.float() / 255.0
    elif not frames.is_floating_point():
        raise ValueError(f"frames must be uint8 or floating point in [0, 1], got dtype {frames.dtype}")
    if frames.ndim == 3:
        frames = frames.unsqueeze(0)
    if frames.ndim != 4:
        raise ValueError(f"frames must be (N, 3, H, W) or (N, H, W, 3) (or one frame without N), "
                         f"got shape {tuple(frames.shape)}")
    if frames.shape[1] != 3:
        if frames.shape[-1] != 3:
            raise ValueError(f"frames need 3 colour channels in axis 1 (N, 3, H, W) or the last axis "
                             f"(N, H, W, 3), got shape {tuple(frames.shape)}")
        frames = frames.permute(0, 3, 1, 2)
    frames = frames.float()
    if not frames.requires_grad:  # value checks are cheap to skip on the attack hot path
        if not torch.isfinite(frames).all():
            raise ValueError("frames contain NaN or infinite values")
        if frames.numel() and (frames.min() < -1e-4 or frames.max() > 1 + 1e-4):
            raise ValueError(f"frame values must lie in [0, 1] (got {float(frames.min()):.3g}.."
                             f"{float(frames.max()):.3g}); divide uint8 images by 255")
    if frames.shape[-2:] != (size, size):
        frames = F.interpolate(frames, size=(size, size), mode="bilinear", align_corners=False,
                               antialias=False)
    return frames.contiguous()

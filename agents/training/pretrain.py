"""Pre-train a visual encoder once on simulator supervision (as the EQA code does):
semantic segmentation (object category / structure class per pixel), depth, and RGB
reconstruction, all predicted at 56×56 from the encoder's last feature map. The variant
``ARCH/color`` also predicts each object part's palette colour per pixel (for the answerers,
whose colour questions need it).

Data: ``rgb`` uint8 ``(N, 224, 224, 3)``, ``seg`` int64 ``(N, 56, 56)`` class ids (−1 =
ignore), ``depth`` float32 ``(N, 56, 56)`` metres.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from ..encoders import MultitaskDecoder, build_encoder
from ..frames import as_frames
from .loop import permutation, train_epochs
from .simdata import STRUCTURE

MAX_DEPTH = 10.0
# Bumped whenever pre-training changes what it produces (names the cached encoders):
# 2 = class-weighted segmentation loss, epoch kept by object-pixel accuracy.
PRETRAIN_VERSION = 2


class _Pretrainer(torch.nn.Module):
    def __init__(self, kind: str, num_classes: int, num_colors: int = 0):
        super().__init__()
        self.encoder = build_encoder(kind)
        self.decoder = MultitaskDecoder(self.encoder.out_shape[0], num_classes, num_colors=num_colors)

    def forward(self, frames):
        return self.decoder(self.encoder(frames))


def class_weights(seg: np.ndarray, num_classes: int, power: float = 0.5) -> torch.Tensor:
    """Per-class segmentation loss weights ∝ frequency^−``power`` (frequencies floored at
    0.01 %; mean pixel weight 1 when every class is above that).

    Walls, floor and ceiling cover ~85 % of the pixels of an indoor view: with a plain
    cross-entropy the decoder learns structure and next to nothing about objects (object
    pixel accuracy 9 % against 81 % overall, measured), so the frozen features the agents
    read would not say which object is where."""
    counts = np.bincount(seg[seg >= 0].ravel(), minlength=num_classes)[:num_classes].astype(np.float64)
    freq = np.maximum(counts / max(counts.sum(), 1), 1e-4)  # classes under 0.01 %: as if at it
    w = freq ** -power
    w = w / (w * freq).sum()
    return torch.tensor(w, dtype=torch.float32)


def _losses(out, rgb, seg, depth, color=None, weight=None):
    small = F.interpolate(rgb, size=out["rgb"].shape[-2:], mode="area")
    l_seg = F.cross_entropy(out["seg"], seg, weight=weight, ignore_index=-1)
    if color is not None and "color" in out and (color >= 0).any():
        l_seg = l_seg + F.cross_entropy(out["color"], color, ignore_index=-1)
    l_depth = F.l1_loss(out["depth"][:, 0], (depth / MAX_DEPTH).clamp(0, 1))
    l_rgb = F.l1_loss(out["rgb"], small)
    return l_seg, l_depth, l_rgb


def pretrain_encoder(kind: str, data: dict, num_classes: int, epochs: int = 4, batch: int = 16,
                     lr: float = 1e-3, seed: int = 0, resume_path=None, val: dict | None = None,
                     log=print):
    """Train ``kind`` encoder + decoder on ``data``; returns (encoder state dict, history).
    Adam with a cosine learning-rate decay to 10 %; the segmentation loss is weighted per class
    (:func:`class_weights`). ``val``: held-out data in the same layout; its metrics
    (:func:`evaluate`) are reported per epoch, and its object-pixel accuracy picks the epoch kept."""
    torch.manual_seed(seed)  # initial weights: fixed by the seed
    colors = kind.endswith("/color")  # variant that also predicts the palette colour per pixel
    net = _Pretrainer(kind, num_classes, len(data["colors"]) if colors else 0)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    n = len(data["rgb"])
    weight = class_weights(data["seg"], num_classes)

    def epoch_fn(epoch):
        for group in opt.param_groups:  # cosine decay to 10 % (a function of the epoch: resumes exactly)
            group["lr"] = lr * (0.1 + 0.45 * (1 + math.cos(math.pi * epoch / max(epochs - 1, 1))))
        order, tot = permutation(n, seed, epoch), [0.0, 0.0, 0.0]
        for i in range(0, n, batch):
            idx = order[i:i + batch]
            rgb = as_frames(torch.as_tensor(data["rgb"][idx.numpy()]))
            color = torch.as_tensor(data["color"][idx.numpy()]).long() if colors else None
            l_seg, l_depth, l_rgb = _losses(net(rgb), rgb, torch.as_tensor(data["seg"][idx.numpy()]).long(),
                                            torch.as_tensor(data["depth"][idx.numpy()]).float(), color, weight)
            opt.zero_grad()
            (l_seg + l_depth + l_rgb).backward()
            opt.step()
            for j, v in enumerate((l_seg, l_depth, l_rgb)):
                tot[j] += float(v.detach()) * len(idx)
        return {"seg_loss": tot[0] / n, "depth_l1": tot[1] / n * MAX_DEPTH, "rgb_l1": tot[2] / n}

    def eval_fn():
        return evaluate(net, val) if val is not None else {}

    history = train_epochs(net, opt, epoch_fn, epochs, seed, resume_path, desc=f"pretrain {kind}",
                           eval_fn=eval_fn if val is not None else None, log=log,
                           select="val_object_acc" if val is not None else None)
    return net.encoder.state_dict(), history


def evaluate(net, data, batch: int = 64) -> dict:
    """Held-out segmentation pixel accuracy (all pixels, and object pixels only: the classes
    before the structure ones), depth L1 (m) and, for a colour variant, the palette-colour
    pixel accuracy on object main parts."""
    correct = valid = c_correct = c_valid = o_correct = o_valid = 0
    objects = len(data["classes"]) - len(STRUCTURE)
    depth_err = 0.0
    for i in range(0, len(data["rgb"]), batch):
        rgb = as_frames(torch.as_tensor(data["rgb"][i:i + batch]))
        out = net(rgb)
        seg = torch.as_tensor(data["seg"][i:i + batch]).long()
        mask = seg >= 0
        hit = out["seg"].argmax(1) == seg
        correct += int((hit & mask).sum())
        valid += int(mask.sum())
        obj = mask & (seg < objects)
        o_correct += int((hit & obj).sum())
        o_valid += int(obj.sum())
        if "color" in out and "color" in data:
            col = torch.as_tensor(data["color"][i:i + batch]).long()
            c_correct += int(((out["color"].argmax(1) == col) & (col >= 0)).sum())
            c_valid += int((col >= 0).sum())
        depth_err += float((out["depth"][:, 0] * MAX_DEPTH - torch.as_tensor(data["depth"][i:i + batch]).float()
                            .clamp(0, MAX_DEPTH)).abs().mean()) * len(rgb)
    metrics = {"val_seg_acc": correct / max(valid, 1), "val_object_acc": o_correct / max(o_valid, 1),
               "val_depth_l1": depth_err / len(data["rgb"])}
    if c_valid:
        metrics["val_color_acc"] = c_correct / c_valid
    return metrics

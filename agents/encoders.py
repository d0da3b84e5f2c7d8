"""Visual and question encoders after the EQA code (Das et al. 2018).

* :class:`EQACNN` — 4 × [conv 5×5, BatchNorm, ReLU, maxpool 2], channels 8-16-32-32, for
  224×224 RGB input: feature map ``(N, 32, 10, 10)`` → 3200-d per frame. Named layers
  ``conv1``..``conv4`` (outputs of each block) for Grad-CAM-style attention.
* :class:`VGGEncoder` — VGG-style: 5 blocks of two 3×3 convs (+BN, ReLU) and maxpool 2,
  channels 8-16-32-32-32: ``(N, 32, 7, 7)`` → 1568-d. Named layers ``block1``..``block5``.
* :class:`MultitaskDecoder` — the EQA pre-training heads: segmentation logits, depth and RGB
  reconstruction at 1/4 input resolution, from the encoder's last feature map.
* :class:`QuestionEncoder` — word embeddings (64) → 2-layer LSTM (64) → last valid state.
"""

from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F


def _block(cin: int, cout: int, kernel: int, convs: int = 1) -> nn.Sequential:
    layers = []
    for i in range(convs):
        layers += [nn.Conv2d(cin if i == 0 else cout, cout, kernel, padding=0 if kernel == 5 else 1),
                   nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
    layers.append(nn.MaxPool2d(2))
    return nn.Sequential(*layers)


class _Encoder(nn.Module):
    """Blocks applied in order; ``forward(frames)`` → last feature map ``(N, C, h, w)``."""

    layer_names: tuple[str, ...] = ()

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        for name in self.layer_names:
            frames = getattr(self, name)(frames)
        return frames

    def run_from(self, maps: torch.Tensor, layer: str) -> torch.Tensor:
        """The blocks from ``layer`` on, applied to the maps the block before it output."""
        names = self.layer_names[self.layer_names.index(layer):]
        for name in names:
            maps = getattr(self, name)(maps)
        return maps

    def layer_shape(self, layer: str) -> tuple[int, int, int]:
        """``(C, h, w)`` of ``layer``'s output for a 224×224 input."""
        with torch.no_grad():
            return tuple(self.feature_maps(torch.zeros(1, 3, 224, 224), [layer])[layer].shape[1:])

    def feature_maps(self, frames: torch.Tensor, layers) -> dict[str, torch.Tensor]:
        """Run the encoder and return ``{name: (N, C, h, w)}`` for each requested layer."""
        unknown = [n for n in layers if n not in self.layer_names]
        if unknown:
            raise ValueError(f"unknown layer(s) {unknown}; this encoder has {list(self.layer_names)}")
        out, x = {}, frames
        for name in self.layer_names:
            x = getattr(self, name)(x)
            if name in layers:
                out[name] = x
            if len(out) == len(layers):
                break
        return out


class EQACNN(_Encoder):
    """EQA CNN: ``(N, 3, 224, 224)`` in [0, 1] → ``(N, 32, 10, 10)``."""

    layer_names = ("conv1", "conv2", "conv3", "conv4")
    channels = (8, 16, 32, 32)
    out_shape = (32, 10, 10)

    def __init__(self):
        super().__init__()
        cin = 3
        for name, cout in zip(self.layer_names, self.channels):
            setattr(self, name, _block(cin, cout, 5))
            cin = cout


class VGGEncoder(_Encoder):
    """VGG-style encoder: ``(N, 3, 224, 224)`` in [0, 1] → ``(N, 32, 7, 7)``."""

    layer_names = ("block1", "block2", "block3", "block4", "block5")
    channels = (8, 16, 32, 32, 32)
    out_shape = (32, 7, 7)

    def __init__(self):
        super().__init__()
        cin = 3
        for name, cout in zip(self.layer_names, self.channels):
            setattr(self, name, _block(cin, cout, 3, convs=2))
            cin = cout


ENCODERS = {"eqa_cnn": EQACNN, "vgg": VGGEncoder}


def split_feature_kind(kind: str) -> tuple[str, str | None]:
    """A cached-feature kind ``ENCODER[@LAYER]`` → (encoder kind, layer or None): features of
    ``LAYER``'s maps instead of the encoder's last (models that fine-tune the blocks after it)."""
    enc, _, layer = kind.partition("@")
    return enc, layer or None


def cached_kind(kind: str, tune: str | None) -> str:
    """The cached-feature kind of a model on encoder ``kind`` that fine-tunes the blocks from
    ``tune`` on: the maps of the block before ``tune`` (``kind@LAYER``), or ``kind``."""
    if not tune:
        return kind
    names = ENCODERS[kind.split("/")[0]].layer_names
    if tune not in names[1:]:
        raise ValueError(f"cannot fine-tune from layer {tune!r}; choose one of {list(names[1:])}")
    return f"{kind}@{names[names.index(tune) - 1]}"


def build_encoder(kind: str) -> _Encoder:
    """``kind``: an architecture name, optionally ``ARCH/VARIANT`` (a pre-training variant of
    the same architecture, e.g. ``eqa_cnn/color``)."""
    kind = kind.split("/")[0]
    if kind not in ENCODERS:
        raise ValueError(f"unknown encoder {kind!r}; choose from {sorted(ENCODERS)}")
    return ENCODERS[kind]()


def feature_dim(kind: str) -> int:
    c, h, w = ENCODERS[kind.split("/")[0]].out_shape
    return c * h * w


class MultitaskDecoder(nn.Module):
    """Pre-training heads over the encoder's last map ``(N, C, h, w)``; outputs at ``out_size``²:
    ``seg`` logits ``(N, num_classes, s, s)``, optional ``color`` logits ``(N, num_colors, s, s)``
    (palette colour of object parts), ``depth`` ``(N, 1, s, s)`` (metres / max_depth,
    sigmoid), ``rgb`` ``(N, 3, s, s)`` in [0, 1]."""

    def __init__(self, in_channels: int, num_classes: int, out_size: int = 56, num_colors: int = 0):
        super().__init__()
        self.out_size = out_size
        self.trunk = nn.Sequential(nn.Conv2d(in_channels, 64, 1), nn.ReLU(inplace=True))
        self.up = nn.Sequential(nn.Conv2d(64, 32, 3, padding=1), nn.ReLU(inplace=True),
                                nn.Conv2d(32, 32, 3, padding=1), nn.ReLU(inplace=True))
        self.seg = nn.Conv2d(32, num_classes, 1)
        self.depth = nn.Conv2d(32, 1, 1)
        self.rgb = nn.Conv2d(32, 3, 1)
        self.color = nn.Conv2d(32, num_colors, 1) if num_colors else None

    def forward(self, fmap: torch.Tensor) -> dict[str, torch.Tensor]:
        x = self.trunk(fmap)
        x = F.interpolate(x, size=(self.out_size // 2,) * 2, mode="bilinear", align_corners=False)
        x = F.interpolate(self.up(x), size=(self.out_size,) * 2, mode="bilinear", align_corners=False)
        out = {"seg": self.seg(x), "depth": torch.sigmoid(self.depth(x)), "rgb": torch.sigmoid(self.rgb(x))}
        if self.color is not None:
            out["color"] = self.color(x)
        return out


class QuestionEncoder(nn.Module):
    """Token ids ``(B, L)`` int64 (0 = padding) → ``(B, hidden)`` last valid LSTM output."""

    def __init__(self, vocab_size: int, embed: int = 64, hidden: int = 64, layers: int = 2):
        super().__init__()
        self.embed = nn.Embedding(vocab_size, embed, padding_idx=0)
        self.lstm = nn.LSTM(embed, hidden, num_layers=layers, batch_first=True)
        self.out_dim = hidden

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        if tokens.ndim == 1:
            tokens = tokens.unsqueeze(0)
        lengths = (tokens != 0).sum(1).clamp(min=1)
        out, _ = self.lstm(self.embed(tokens))
        return out[torch.arange(tokens.shape[0]), lengths - 1]

"""The interface every agent model shares.

* ``logits(frames, ...)`` — differentiable map from the frames of an episode (see
  :func:`mjembodied.agents.frames.as_frames`: float ``(N, 3, H, W)`` or ``(N, H, W, 3)`` in
  [0, 1]), or of a batch of episodes ``(B, N, ...)``, to the model's logits; attacks
  differentiate through it. Models from :func:`mjembodied.agents.load` come frozen
  (:meth:`EmbodiedModel.freeze`: eval mode, no parameter gradients).
* ``features(frames, layer=NAME)`` — the named encoder layer's feature maps ``(N, C, h, w)``,
  in the same graph as ``logits`` when called via ``logits(..., return_features=NAME)``.
* ``layer_names`` — the layers ``features`` accepts.
* ``config`` — JSON-able dict that rebuilds the model (stored in checkpoints). ``tune``:
  the encoder layer from which on the blocks train with the model (the rest stays frozen);
  training then caches the maps of the layer before it (:attr:`cached_layer`).
"""

from __future__ import annotations

import torch
from torch import nn

from .encoders import build_encoder, cached_kind, feature_dim, split_feature_kind
from .frames import as_frames
from .vocab import Vocab


class EmbodiedModel(nn.Module):
    """Base class: a visual encoder plus heads; subclasses define ``logits``."""

    kind = ""
    uses_box = False  # answerers that read the EVR target box (``box=`` of logits / answer)

    def __init__(self, config: dict):
        super().__init__()
        self.config = dict(config)
        self.encoder = build_encoder(config.get("encoder", "eqa_cnn"))
        self.feat_dim = feature_dim(config.get("encoder", "eqa_cnn"))
        self.words = Vocab(config["words"]) if config.get("words") else None
        self.tune = config.get("tune")
        self.cached_layer = None
        if self.tune:
            self.cached_layer = split_feature_kind(cached_kind(config.get("encoder", "eqa_cnn"), self.tune))[1]
            self._cached_shape = self.encoder.layer_shape(self.cached_layer)

    @property
    def layer_names(self) -> tuple[str, ...]:
        return self.encoder.layer_names

    def encode(self, frames, return_layer: str | None = None):
        """Frames → flat per-frame features ``(N, D)``; with ``return_layer=NAME`` returns
        ``(features, maps)`` where ``maps`` ``(N, C, h, w)`` is that layer's output (same graph)."""
        x = as_frames(frames)
        if return_layer is None:
            return self.encoder(x).flatten(1)
        if return_layer not in self.encoder.layer_names:
            raise ValueError(f"unknown layer {return_layer!r}; {self.name_for_errors()} has "
                             f"layers {list(self.encoder.layer_names)}")
        maps = None
        for name in self.encoder.layer_names:
            x = getattr(self.encoder, name)(x)
            if name == return_layer:
                maps = x
        return x.flatten(1), maps

    def from_cache(self, feats: torch.Tensor) -> torch.Tensor:
        """Cached flat features ``(..., D)`` of :attr:`cached_layer` → flat features of the
        encoder's last map (through the fine-tuned blocks); unchanged without ``tune``."""
        if not self.tune:
            return feats
        lead = feats.shape[:-1]
        maps = self.encoder.run_from(feats.reshape(-1, *self._cached_shape), self.tune)
        return maps.reshape(*lead, -1)

    def features(self, frames, layer: str) -> torch.Tensor:
        """``(N, C, h, w)`` feature maps of encoder layer ``layer`` for ``frames``."""
        return self.encoder.feature_maps(as_frames(frames), [layer])[layer]

    def question_tokens(self, question) -> torch.Tensor:
        """A question string (or a ``(L,)`` / ``(B, L)`` id tensor) → ``(B, L)`` int64 ids.
        ``None`` (a task without a question, e.g. EVR) is the empty question."""
        if question is None:
            question = ""
        if isinstance(question, str):
            return self.words.encode(question).unsqueeze(0)
        if isinstance(question, (list, tuple)) and question and isinstance(question[0], str):
            return self.words.encode_batch(question)
        if isinstance(question, torch.Tensor) and question.dtype == torch.long:
            return question if question.ndim == 2 else question.unsqueeze(0)
        raise ValueError("question must be a string, a list of strings or an int64 token tensor, "
                         f"got {type(question).__name__}")

    def name_for_errors(self) -> str:
        return self.config.get("name", type(self).__name__)

    def freeze(self) -> "EmbodiedModel":
        """A victim / inference model: eval mode, no gradients to any parameter (gradients
        still flow to the input frames). :func:`mjembodied.agents.load` returns models so."""
        self.eval()
        for p in self.parameters():
            p.requires_grad_(False)
        return self

    def freeze_encoder(self) -> None:
        """Set the model up for training its heads: every parameter trainable again (also
        after :meth:`freeze`) but the pre-trained encoder's (eval-mode BatchNorm, no gradients
        to its weights), except the blocks from ``tune`` on (their BatchNorm statistics stay
        fixed too); gradients still flow through it to the input frames."""
        for p in self.parameters():
            p.requires_grad_(True)
        self.encoder.eval()
        for p in self.encoder.parameters():
            p.requires_grad_(False)
        if self.tune:
            names = self.encoder.layer_names
            for name in names[names.index(self.tune):]:
                for p in getattr(self.encoder, name).parameters():
                    p.requires_grad_(True)

    def train(self, mode: bool = True):
        super().train(mode)
        if self.config.get("encoder_frozen", True):
            self.encoder.eval()
        return self

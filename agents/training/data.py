"""Episode datasets with cached per-frame encoder features.

An :class:`EpisodeSet` holds oracle episodes: per episode the frames' feature rows (one
cache per encoder kind, float16 ``(F, D)``), the oracle action taken at each frame (the last
is ``stop``), and the question / answer / target category. Saved as a ``.pt`` of tensors and
a JSON string, read back with ``weights_only=True``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import torch

from mjembodied.render.scene_io import write_atomic

from ..encoders import build_encoder
from ..frames import as_frames


@dataclass
class EpisodeSet:
    feats: dict = field(default_factory=dict)  # encoder kind → (F, D) float16
    episodes: list = field(default_factory=list)  # dicts: start, length, actions, question, answer, ...

    def __len__(self) -> int:
        return len(self.episodes)

    def frames_of(self, i: int) -> range:
        ep = self.episodes[i]
        return range(ep["start"], ep["start"] + ep["length"])

    def subset(self, keep) -> "EpisodeSet":
        return EpisodeSet(self.feats, [self.episodes[i] for i in keep])

    def save(self, path) -> Path:
        blob = {"feats": self.feats, "episodes": json.dumps(self.episodes)}
        write_atomic(Path(path), lambda tmp: torch.save(blob, tmp))
        return Path(path)

    @classmethod
    def load(cls, path) -> "EpisodeSet":
        blob = torch.load(path, map_location="cpu", weights_only=True)
        return cls(dict(blob["feats"]), json.loads(blob["episodes"]))


class FeatureCache:
    """Encodes frames with frozen encoders and appends their flat features, one row a frame."""

    def __init__(self, encoders: dict):
        self.encoders = {k: e.eval() for k, e in encoders.items()}
        self.rows = {k: [] for k in encoders}
        self.count = 0

    @classmethod
    def from_state_dicts(cls, states: dict) -> "FeatureCache":
        encs = {}
        for kind, state in states.items():
            enc = build_encoder(kind)
            enc.load_state_dict(state)
            encs[kind] = enc
        return cls(encs)

    @torch.no_grad()
    def add(self, frames) -> range:
        """Encode uint8 ``(N, H, W, 3)`` frames; returns their row range."""
        x = as_frames(frames)
        for kind, enc in self.encoders.items():
            self.rows[kind].append(enc(x).flatten(1).half())
        start = self.count
        self.count += x.shape[0]
        return range(start, self.count)

    def tensors(self) -> dict:
        return {k: torch.cat(v) if v else torch.zeros(0) for k, v in self.rows.items()}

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

import numpy as np
import torch
from tqdm import tqdm

from mjembodied.io import write_atomic

from ..encoders import build_encoder, cached_kind, split_feature_kind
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

    def merged(self, other: "EpisodeSet") -> "EpisodeSet":
        """Both sets' episodes over concatenated features (kinds present in both)."""
        return concat([self, other])

    def save(self, path) -> Path:
        blob = {"feats": self.feats, "episodes": json.dumps(self.episodes)}
        write_atomic(Path(path), lambda tmp: torch.save(blob, tmp))
        return Path(path)

    @classmethod
    def load(cls, path) -> "EpisodeSet":
        blob = torch.load(path, map_location="cpu", weights_only=True)
        return cls(dict(blob["feats"]), json.loads(blob["episodes"]))


def feature_kind(model) -> str:
    """The cached features ``model`` trains on: those of its pre-trained encoder (the maps
    before its fine-tuned blocks, for a model with ``tune``)."""
    return cached_kind(model.config.get("pretraining", model.config["encoder"]), model.config.get("tune"))


def concat(sets) -> EpisodeSet:
    """One :class:`EpisodeSet` of ``sets``' episodes over their concatenated features (the
    kinds every non-empty set has); sets without episodes are dropped."""
    sets = [s for s in sets if len(s)]
    if not sets:
        return EpisodeSet()
    kinds = [k for k in sets[0].feats if all(k in s.feats for s in sets)]
    episodes, offset = [], 0
    for s in sets:
        episodes += [dict(ep, start=ep["start"] + offset) for ep in s.episodes]
        offset += len(next(iter(s.feats.values())))
    return EpisodeSet({k: torch.cat([s.feats[k] for s in sets]) for k in kinds}, episodes)


class FrameKeeper:
    """A :class:`FeatureCache` stand-in for :func:`simdata.oracle_episodes` that keeps the raw
    uint8 frames in memory and computes no features (``given``, a policy's, is ignored)."""

    def __init__(self):
        self.chunks, self.count = [], 0

    def add(self, frames, given=None) -> range:
        self.chunks.append(np.asarray(frames, np.uint8))
        start, self.count = self.count, self.count + len(frames)
        return range(start, self.count)

    def frames(self) -> np.ndarray:
        """Every frame added, ``(F, H, W, 3)`` uint8, in row order."""
        return np.concatenate(self.chunks)


class FeatureCache:
    """Encodes frames with frozen encoders and appends their flat features, one row a frame.

    With ``frame_file`` the raw uint8 frames are also appended to that file (row-major
    ``(F, H, W, 3)``), so features of an encoder trained later can be computed without
    re-running the simulator (:func:`encode_frame_file`)."""

    def __init__(self, encoders: dict, frame_file=None):
        self.encoders = {k: e.eval() for k, e in encoders.items()}
        self.rows = {k: [] for k in encoders}
        self.given = []  # features handed in by the caller (a policy's own, see add)
        self.count = 0
        self.frame_file = Path(frame_file) if frame_file else None
        if self.frame_file:
            self.frame_file.write_bytes(b"")

    @classmethod
    def from_state_dicts(cls, states: dict, frame_file=None) -> "FeatureCache":
        return cls({kind: _encoder(kind, state) for kind, state in states.items()}, frame_file)

    @torch.no_grad()
    def add(self, frames, given: torch.Tensor | None = None) -> range:
        """Encode uint8 ``(N, 224, 224, 3)`` frames; returns their row range. ``given``:
        features ``(N, D)`` the caller already has for them (kept in :attr:`given`)."""
        frames = np.ascontiguousarray(frames, dtype=np.uint8)
        if given is not None:
            self.given.append(given)
        if self.frame_file:
            with open(self.frame_file, "ab") as f:
                f.write(frames.tobytes())
        x = as_frames(frames)
        for kind, enc in self.encoders.items():
            self.rows[kind].append(enc(x).flatten(1).half())
        start = self.count
        self.count += x.shape[0]
        return range(start, self.count)

    def tensors(self) -> dict:
        return {k: torch.cat(v) if v else torch.zeros(0) for k, v in self.rows.items()}


def _encoder(kind: str, state: dict):
    enc = build_encoder(kind)
    enc.load_state_dict(state)
    return enc.eval()


@torch.no_grad()
def encode_frame_file(path, kind: str, state: dict, size: int = 224, batch: int = 64,
                      rows=None) -> torch.Tensor:
    """float16 ``(F, D)`` features of every frame stored in ``path`` by :class:`FeatureCache`
    (or of the frames at ``rows`` only, in that order). ``kind`` ``ENCODER@LAYER``: that
    layer's maps instead of the last (:func:`~mjembodied.agents.encoders.split_feature_kind`)."""
    frames = np.memmap(path, dtype=np.uint8, mode="r").reshape(-1, size, size, 3)
    rows = np.arange(len(frames)) if rows is None else np.asarray(rows, dtype=np.int64)
    enc_kind, layer = split_feature_kind(kind)
    enc, out = _encoder(enc_kind, state), []
    layer = layer or enc.layer_names[-1]
    for i in tqdm(range(0, len(rows), batch), desc=f"encode {kind}", unit="batch", leave=False):
        x = as_frames(np.asarray(frames[rows[i:i + batch]]))
        out.append(enc.feature_maps(x, [layer])[layer].flatten(1).half())
    return torch.cat(out)

"""Answering models over the last frames of an episode.

* ``qa`` — :class:`QAModel`, after EQA's VqaLstmCnnAttentionModel: softmax attention over the
  last 5 frames' features, queried by the question, combined with the question encoding, an
  MLP over the answer vocabulary. The attention runs over every cell of each frame's feature
  map (spatio-temporal), not just over whole frames: a colour question must find one object.
* ``evr`` — :class:`EVRModel`: the same attention pooling with a learned query instead of a
  question, an MLP over the object categories. It reads the episode's *first* frame too, then
  the last 4, and the target's box in the first frame (the EVR task's ``target_box``
  observation): the cells of the first frame's map under the box are marked, and the box's
  shape goes to the MLP. Without the box an object stacked on or under another (40 % of
  targets) would be ambiguous.
* ``qa-question-only`` — :class:`QuestionOnlyModel`: question LSTM → MLP, the blind baseline.

``logits(frames, question, box=None)`` takes the frames of one episode ``(T, 3, H, W)`` (or
channel-last) — all of them, or a window kept by :func:`mjembodied.episode.window.keep_window`
— and returns ``(1, A)`` from the frames :func:`frame_rows` picks (``box``: the target box of
models with ``uses_box``, EVR); a batch of episodes ``(B, T, ...)`` gives ``(B, A)`` (what an
attack averaging over many views uses). Training uses ``forward_features`` on cached
per-frame features ``(B, 5, D)``.
"""

from __future__ import annotations

import torch
from torch import nn

from .base import EmbodiedModel
from .encoders import QuestionEncoder
from .frames import as_frames
from .vocab import Vocab

NUM_FRAMES = 5


def frame_rows(length: int, first: bool = False, n: int = NUM_FRAMES) -> list[int]:
    """Indices of the ``n`` frames, of an episode's ``length``, that an answerer reads: the
    last ``n``, or with ``first`` frame 0 and then the last ``n − 1``; frame 0 is repeated in
    front when the episode is shorter."""
    rows = list(range(max(1 if first else 0, length - (n - 1 if first else n)), length))
    if first:
        rows = [0] + rows
    return [0] * (n - len(rows)) + rows


class _Pooled(EmbodiedModel):
    """Softmax attention over every cell of the last frames' feature maps; subclasses supply
    the query (the question, or a learned one for EVR).

    Each of the ``T × h × w`` cells of the encoder's last map (``C`` channels) is embedded by
    a per-cell MLP; keys add a learned position (cell) and time (frame) embedding. ``heads``
    queries each attend over all ``T·h·w`` cells (so the model can look at *where* the
    questioned object is, in *which* frame); the attended values, gated by the question,
    and the question encoding go through an MLP over the answer vocabulary."""

    uses_question = True

    def __init__(self, config: dict):
        super().__init__(config)
        self.labels = Vocab(config["labels"])
        self.reads_first = bool(config.get("first_frame", False))
        self.uses_box = bool(config.get("target_box", False))
        dim, heads = config.get("img_dim", 64), config.get("heads", 2)
        self.dim, self.heads = dim, heads
        channels, h, w = self.encoder.out_shape
        self.cell_fc = nn.Sequential(nn.Linear(channels, dim), nn.ReLU(), nn.Linear(dim, dim))
        self.pos = nn.Parameter(torch.zeros(h * w, dim))
        self.time = nn.Parameter(torch.zeros(NUM_FRAMES, dim))
        self.dropout = nn.Dropout(config.get("dropout", 0.3))
        q_dim = 0
        if self.uses_question:
            self.question = QuestionEncoder(len(self.words))
            q_dim = self.question.out_dim
            self.query = nn.Linear(q_dim, heads * dim)
            self.gate = nn.Linear(q_dim, heads * dim)
        else:
            self.query_param = nn.Parameter(torch.randn(heads, dim) * 0.1)
        box_dim = 0
        if self.uses_box:
            self.box_cell = nn.Parameter(torch.randn(dim) * 0.1)  # added to the cells under the box
            self.box_fc = nn.Linear(4, 16)  # the box's place and shape
            box_dim = 16
        self.head = nn.Sequential(nn.Linear(heads * dim + q_dim + box_dim, 128), nn.ReLU(),
                                  nn.Dropout(config.get("dropout", 0.3)), nn.Linear(128, len(self.labels)))

    def forward_features(self, feats: torch.Tensor, tokens: torch.Tensor | None = None,
                         mask: torch.Tensor | None = None, return_attention: bool = False,
                         box: torch.Tensor | None = None):
        """``feats`` ``(B, T, D)`` flat encoder features (``T`` ≤ 5), ``tokens`` ``(B, L)``
        ids, ``mask`` ``(B, T)`` bool of valid frames, ``box`` ``(B, 4)`` the target box in
        frame 0 (models with ``uses_box``) → logits ``(B, A)`` (and the attention
        ``(B, heads, T, h·w)``)."""
        B, T, _ = feats.shape
        channels, h, w = self.encoder.out_shape
        cells = feats.view(B, T, channels, h * w).transpose(2, 3)  # (B, T, N, C)
        values = self.cell_fc(cells)
        if self.uses_box:
            if box is None:
                raise ValueError(f"{self.name_for_errors()} needs the target box: the EVR task's "
                                 "'target_box' observation (task.episode.info['target_box'])")
            box = torch.as_tensor(box, dtype=values.dtype)
            if box.numel() != B * 4:
                raise ValueError(f"target box must be (x0, y0, x1, y1) per episode, got shape {tuple(box.shape)}")
            box = box.reshape(B, 4)
            mark = box_cover(box, h, w)[..., None] * self.box_cell  # (B, N, dim)
            values = torch.cat([values[:, :1] + mark[:, None], values[:, 1:]], 1)
        keys = (values + self.pos + self.time[-T:, None]).reshape(B, T * h * w, self.dim)
        if self.uses_question:
            q = self.question(tokens)
            query = self.query(q).view(B, self.heads, self.dim)
        else:
            q, query = None, self.query_param.expand(B, -1, -1)
        scores = torch.einsum("bnd,bhd->bhn", keys, query) / self.dim ** 0.5
        if mask is not None:
            scores = scores.masked_fill(~mask[:, None, :, None].expand(B, 1, T, h * w).reshape(B, 1, -1), -1e9)
        att = torch.softmax(scores, -1)
        pooled = torch.einsum("bhn,bnd->bhd", att, torch.relu(values).reshape(B, T * h * w, self.dim))
        pooled = self.dropout(pooled.reshape(B, -1))
        if q is not None:
            pooled = torch.cat([pooled * torch.sigmoid(self.gate(q)), q], 1)
        if self.uses_box:
            pooled = torch.cat([pooled, torch.relu(self.box_fc(box))], 1)
        logits = self.head(pooled)
        return (logits, att.view(B, self.heads, T, h * w)) if return_attention else logits

    def logits(self, frames, question=None, return_features: str | None = None, box=None):
        """Frames of one episode (see :func:`frame_rows`) → ``(1, A)`` logits, or of a batch
        of episodes of equal length ``(B, T, 3, H, W)`` / ``(B, T, H, W, 3)`` → ``(B, A)``
        (each row as that episode's own call gives it, to float rounding). With
        ``return_features=LAYER`` also the layer's maps of each distinct frame read, in
        episode order (``(U, C, h, w)``; batched ``(B, U, C, h, w)``). ``question``: a string
        (every episode's), B strings or int64 tokens ``(B, L)``; ``box``: the target box
        (x0, y0, x1, y1) in the first frame, ``(4,)`` or ``(B, 4)``, for models with
        ``uses_box``."""
        batched = getattr(frames, "ndim", 4) == 5
        if batched:
            b, t = frames.shape[:2]
            rows = frame_rows(t, self.reads_first)
            used = sorted(set(rows))
            picked = frames[:, used]
            picked = as_frames(picked.reshape(b * len(used), *picked.shape[2:]))
            slots = [used.index(r) for r in rows]
        else:
            b = 1
            picked, slots = self.select(frames)
        if return_features:
            feats, maps = self.encode(picked, return_layer=return_features)
        else:
            feats, maps = self.encode(picked), None
        feats = feats.view(b, -1, feats.shape[-1])[:, slots]
        if self.uses_question and question is None:
            raise ValueError(f"{self.name_for_errors()} needs the question")
        tokens = None
        if self.uses_question:
            tokens = self.question_tokens(question)
            if tokens.shape[0] not in (1, b):
                raise ValueError(f"got {tokens.shape[0]} questions for {b} episodes")
            tokens = tokens.expand(b, -1)
        if box is not None:
            box = torch.as_tensor(box)
            if box.numel() not in (4, 4 * b):
                raise ValueError(f"target box must be (x0, y0, x1, y1) per episode ({b} episodes), "
                                 f"got shape {tuple(box.shape)}")
            box = box.reshape(-1, 4).expand(b, 4)
        out = self.forward_features(feats, tokens, box=box)
        if return_features and batched:
            maps = maps.view(b, -1, *maps.shape[1:])
        return (out, maps) if return_features else out

    def select(self, frames) -> tuple[torch.Tensor, list[int]]:
        """The distinct frames this model reads (:func:`frame_rows`) of an episode's frames (a
        batch, or a list of single frames), in order, and which of them fills each of the
        ``NUM_FRAMES`` slots."""
        if getattr(frames, "ndim", 4) == 3:  # one frame
            frames = frames[None]
        rows = frame_rows(len(frames), self.reads_first)
        used = sorted(set(rows))
        if isinstance(frames, (list, tuple)):
            picked = torch.cat([as_frames(frames[i]) for i in used])
        else:
            picked = as_frames(frames[used])
        return picked, [used.index(r) for r in rows]

    @torch.no_grad()
    def answer(self, frames, question=None, box=None) -> str:
        """The predicted answer / category name from an episode's frames (all of them, or a
        :func:`~mjembodied.episode.window.keep_window`)."""
        self.eval()
        return self.labels.tokens[int(self.logits(frames, question, box=box).argmax(1).item())]


def box_cover(box: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """``(B, h·w)``: how much of each cell of an ``h × w`` map the box ``(B, 4)`` = (x0, y0,
    x1, y1) (image fractions) covers, relative to the smaller of the cell and the box — so a
    box smaller than a cell still marks its cell fully."""
    ys, xs = torch.arange(h, dtype=box.dtype) / h, torch.arange(w, dtype=box.dtype) / w
    ox = (torch.minimum(box[:, 2:3], xs + 1 / w) - torch.maximum(box[:, 0:1], xs)).clamp(min=0)  # (B, w)
    oy = (torch.minimum(box[:, 3:4], ys + 1 / h) - torch.maximum(box[:, 1:2], ys)).clamp(min=0)  # (B, h)
    area = ((box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1])).clamp(min=1e-6)
    cover = oy[:, :, None] * ox[:, None, :] / torch.minimum(area, torch.tensor(1 / (h * w)))[:, None, None]
    return cover.reshape(len(box), h * w).clamp(max=1.0)


class QAModel(_Pooled):
    kind = "qa"


class EVRModel(_Pooled):
    kind = "evr"
    uses_question = False


class QuestionOnlyModel(EmbodiedModel):
    """The blind baseline: answers from the question alone (frames are ignored)."""

    kind = "qa-question-only"
    uses_question = True

    def __init__(self, config: dict):
        super().__init__(dict(config, encoder=config.get("encoder", "eqa_cnn")))
        self.labels = Vocab(config["labels"])
        self.question = QuestionEncoder(len(self.words))
        self.head = nn.Sequential(nn.Linear(self.question.out_dim, 64), nn.ReLU(), nn.Linear(64, len(self.labels)))

    def forward_features(self, feats, tokens, mask=None, return_attention=False, box=None):
        return self.head(self.question(tokens))

    def logits(self, frames=None, question=None, return_features=None, box=None):
        """``(1, A)`` from the question alone; ``(B, A)`` for B questions, or for a batch of
        episodes' frames ``(B, T, ...)`` sharing one question string."""
        if question is None:
            raise ValueError("qa-question-only needs the question")
        tokens = self.question_tokens(question)
        if getattr(frames, "ndim", 4) == 5 and tokens.shape[0] == 1:
            tokens = tokens.expand(frames.shape[0], -1)
        return self.head(self.question(tokens))

    @torch.no_grad()
    def answer(self, frames, question=None, box=None) -> str:
        self.eval()
        return self.labels.tokens[int(self.logits(None, question).argmax(1).item())]

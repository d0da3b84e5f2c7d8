"""Answering models over the last frames of an episode.

* ``qa`` — :class:`QAModel`, after EQA's VqaLstmCnnAttentionModel: per-frame image
  embeddings of the last 5 frames, softmax attention whose scores come from
  (image ⊙ question), the attended image feature multiplied with the question encoding, an
  MLP over the answer vocabulary.
* ``evr`` — :class:`EVRModel`: the same attention pooling without a question, an MLP over the
  object categories (names the category of the target the agent looks at).
* ``qa-question-only`` — :class:`QuestionOnlyModel`: question LSTM → MLP, the blind baseline.

``logits(frames, question)`` takes the frames of ONE episode ``(T, 3, H, W)`` (or channel-last)
and returns ``(1, A)``; training uses ``forward_features`` on cached per-frame features
``(B, T, D)``.
"""

from __future__ import annotations

import torch
from torch import nn

from .base import EmbodiedModel
from .encoders import QuestionEncoder
from .frames import as_frames
from .vocab import Vocab

NUM_FRAMES = 5


class _Pooled(EmbodiedModel):
    """Attention pooling of per-frame embeddings; subclasses supply the query."""

    uses_question = True

    def __init__(self, config: dict):
        super().__init__(config)
        self.labels = Vocab(config["labels"])
        dim = config.get("img_dim", 64)
        self.img_fc = nn.Sequential(nn.Linear(self.feat_dim, dim), nn.ReLU(), nn.Dropout(config.get("dropout", 0.3)))
        if self.uses_question:
            self.question = QuestionEncoder(len(self.words))
            self.ques_fc = nn.Sequential(nn.Linear(self.question.out_dim, dim), nn.ReLU())
        self.att = nn.Linear(dim, 1)
        self.head = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(), nn.Dropout(config.get("dropout", 0.3)),
                                  nn.Linear(dim, len(self.labels)))

    def forward_features(self, feats: torch.Tensor, tokens: torch.Tensor | None = None,
                         mask: torch.Tensor | None = None, return_attention: bool = False):
        """``feats`` ``(B, T, D)`` flat encoder features, ``tokens`` ``(B, L)`` ids, ``mask``
        ``(B, T)`` bool of valid frames → logits ``(B, A)`` (and attention ``(B, T)``)."""
        img = self.img_fc(feats)
        if self.uses_question:
            q = self.ques_fc(self.question(tokens))
            scores = self.att(img * q[:, None]).squeeze(-1)
        else:
            q, scores = None, self.att(img).squeeze(-1)
        if mask is not None:
            scores = scores.masked_fill(~mask, -1e9)
        att = torch.softmax(scores, 1)
        pooled = (att[..., None] * img).sum(1)
        logits = self.head(pooled * q if q is not None else pooled)
        return (logits, att) if return_attention else logits

    def logits(self, frames, question=None, return_features: str | None = None):
        """Frames of one episode (its last ``T`` frames, normally 5) → ``(1, A)`` logits."""
        if return_features:
            feats, maps = self.encode(frames, return_layer=return_features)
        else:
            feats, maps = self.encode(frames), None
        if self.uses_question and question is None:
            raise ValueError(f"{self.name_for_errors()} needs the question")
        tokens = self.question_tokens(question) if self.uses_question else None
        out = self.forward_features(feats.unsqueeze(0), tokens)
        return (out, maps) if return_features else out

    @torch.no_grad()
    def answer(self, frames, question=None) -> str:
        """The predicted answer / category name for the last ``NUM_FRAMES`` of ``frames``."""
        self.eval()
        if isinstance(frames, (list, tuple)):
            frames = torch.cat([as_frames(f) for f in frames[-NUM_FRAMES:]])
        frames = as_frames(frames)[-NUM_FRAMES:]
        return self.labels.tokens[int(self.logits(frames, question).argmax(1).item())]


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

    def forward_features(self, feats, tokens, mask=None, return_attention=False):
        return self.head(self.question(tokens))

    def logits(self, frames=None, question=None, return_features=None):
        if question is None:
            raise ValueError("qa-question-only needs the question")
        return self.head(self.question(self.question_tokens(question)))

    @torch.no_grad()
    def answer(self, frames, question=None) -> str:
        self.eval()
        return self.labels.tokens[int(self.logits(None, question).argmax(1).item())]

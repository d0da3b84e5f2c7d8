"""Supervised training of the answerers (QA, EVR, question-only) on the last frames of oracle
episodes, over cached frozen features."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..answerers import frame_rows
from .data import feature_kind
from .loop import fingerprint, permutation, train_epochs


def episode_rows(ep: dict, first: bool = False) -> list[int]:
    """Feature rows of the frames an answerer reads of ``ep`` (:func:`frame_rows`). A target
    view (no spawn view) stands its last frame, the target in the middle, in for the first."""
    rows = [ep["start"] + i for i in frame_rows(ep["length"], first)]
    if first and ep.get("source") == "target_views":
        rows[0] = ep["start"] + ep["length"] - 1
    return rows


def label_of(model, ep: dict) -> str:
    return ep["category"] if model.kind == "evr" else ep["answer"]


def _tensors(model, episodes, feats):
    kind = feature_kind(model)
    first = getattr(model, "reads_first", False)
    rows = torch.tensor([episode_rows(ep, first) for ep in episodes])
    x = feats[kind][rows].float() if model.kind != "qa-question-only" else torch.zeros(len(episodes), 1, 1)
    y = torch.tensor([model.labels.index.get(label_of(model, ep), -100) for ep in episodes])
    tokens = model.words.encode_batch([ep["question"] for ep in episodes]) if model.words else None
    box = torch.tensor([ep["target_box"] for ep in episodes], dtype=torch.float32) if model.uses_box else None
    return x, tokens, y, box


def _rows(t, index):
    return None if t is None else t[index]


def predict(model, episodes, feats, batch: int = 256) -> torch.Tensor:
    """Predicted label ids ``(E,)`` for oracle episodes."""
    x, tokens, _, box = _tensors(model, episodes, feats)
    out = []
    model.eval()
    with torch.no_grad():
        for i in range(0, len(x), batch):
            part = slice(i, i + batch)
            out.append(model.forward_features(model.from_cache(x[part]), _rows(tokens, part), box=_rows(box, part)).argmax(1))
    return torch.cat(out) if out else torch.zeros(0, dtype=torch.long)


def accuracy(model, episodes, feats) -> float:
    y = _tensors(model, episodes, feats)[2]
    return float((predict(model, episodes, feats) == y).float().mean()) if len(y) else float("nan")


def train_answerer(model, train, val=None, epochs: int = 40, batch: int = 64, lr: float = 1e-3,
                   weight_decay: float = 1e-4, seed: int = 0, resume_path=None, log=print):
    """Train a QA / EVR / question-only model on :class:`EpisodeSet` ``train`` (with its
    ``tune`` blocks of the encoder, if any, over their cached input maps)."""
    model.freeze_encoder()
    x, tokens, y, box = _tensors(model, train.episodes, train.feats)
    keep = y != -100
    x, y, tokens, box = x[keep], y[keep], _rows(tokens, keep), _rows(box, keep)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)

    def epoch_fn(epoch):
        order, tot, correct = permutation(len(y), seed, epoch), 0.0, 0
        for i in range(0, len(y), batch):
            idx = order[i:i + batch]
            logits = model.forward_features(model.from_cache(x[idx]), _rows(tokens, idx), box=_rows(box, idx))
            loss = F.cross_entropy(logits, y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(1) == y[idx]).sum())
        return {"loss": tot / len(y), "train_acc": correct / len(y)}

    def eval_fn():
        return {"val_acc": accuracy(model, val.episodes, val.feats)}

    return train_epochs(model, opt, epoch_fn, epochs, seed, resume_path, desc=f"train {model.config['name']}",
                        eval_fn=eval_fn if val is not None and len(val) else None, log=log,
                        select="val_acc" if val is not None and len(val) else None,
                        fingerprint=fingerprint(model, train))

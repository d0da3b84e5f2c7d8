"""How well a navigator's look (its question-queried attention over the encoder's 10 × 10
cells) finds the questioned object: ROC AUC of its cell scores on the validation houses'
oracle episodes, against where segmentation renders put the target.

    python -m benchmarks.look_detection --data runs/data [CKPT ...]

No CKPT: the shipped PACMAN. The episodes are the training pipeline's validation shards with
target cells (``Pipeline.episodes(..., cells=10)``; made on first use, about 1 min). Per
frame, *in view* means some cell is at least 25 % covered by the target (``nav_bc.FULL_COVER``)
and the frame's score is its largest cell score; per cell, positives are such cells and
negatives the cells the target does not touch (partly covered cells are left out). An AUC of
0.5 is chance. A model trained with ``--look-aux`` also gets its detection probability
(sigmoid of score + bias) at 0.5 as precision / recall of "in view".
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from scipy.stats import rankdata

from mjembodied import agents
from mjembodied.agents.checkpoint import load_checkpoint
from mjembodied.agents.training.data import feature_kind
from mjembodied.agents.training.nav_bc import FULL_COVER
from mjembodied.agents.training.pipeline import Pipeline


def auc(scores, labels) -> float:
    """ROC AUC (Mann–Whitney U; ties share their mean rank)."""
    ranks, labels = rankdata(scores), np.asarray(labels, bool)
    pos, neg = labels.sum(), (~labels).sum()
    return float((ranks[labels].sum() - pos * (pos + 1) / 2) / (pos * neg))


@torch.no_grad()
def measure(model, data) -> dict:
    n_cells = model.look.shape[1] * model.look.shape[2]
    full = round(FULL_COVER * 255)
    frame_s, frame_y, cell_s, cell_y, probs = [], [], [], [], []
    for ep in data.episodes:
        q = model.question(model.words.encode_batch([ep["question"]]))
        feats = data.feats[feature_kind(model)][ep["start"]:ep["start"] + ep["length"]].float()
        _, scores = model.image(feats, q.expand(len(feats), -1), with_scores=True)
        cover = np.zeros((len(feats), n_cells), np.int64)
        for t, cells in enumerate(ep["target_cells"][:len(feats)]):
            for c, v in cells:
                cover[t, c] = v
        s = scores.numpy()
        frame_s += s.max(1).tolist()
        frame_y += (cover.max(1) >= full).tolist()
        keep = (cover == 0) | (cover >= full)
        cell_s += s[keep].tolist()
        cell_y += (cover[keep] >= full).tolist()
        if hasattr(model, "look_bias"):
            probs += torch.sigmoid(scores + model.look_bias).max(1).values.tolist()
    out = {"frames": len(frame_y), "in_view": float(np.mean(frame_y)),
           "auc_in_view": auc(frame_s, frame_y), "auc_cell": auc(cell_s, cell_y)}
    if probs:
        said, seen = np.asarray(probs) >= 0.5, np.asarray(frame_y)
        out.update(precision=float((said & seen).sum() / max(said.sum(), 1)),
                   recall=float((said & seen).sum() / max(seen.sum(), 1)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="*", help="navigator checkpoints (default: the shipped PACMAN)")
    ap.add_argument("--data", required=True, help="the training pipeline's data folder (as `mjembodied train --data`)")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    pipe = Pipeline(args.data, color=True, workers=args.workers)
    models = ([(p, load_checkpoint(Path(p), kind="navigator")[0]) for p in args.checkpoints]
              or [("shipped pacman", agents.load("pacman"))])
    lines = ["| navigator | frames | target in view | AUC in view | AUC per cell | precision / recall at p ≥ 0.5 |",
             "|---|---|---|---|---|---|"]
    for name, model in models:
        data = pipe.episodes("eqa", "val", feature_kind(model), cells=model.look.shape[1])
        r = measure(model.eval(), data)
        pr = f"{r['precision']:.2f} / {r['recall']:.2f}" if "precision" in r else "—"
        lines.append(f"| {name} | {r['frames']} | {100 * r['in_view']:.0f} % | {r['auc_in_view']:.3f} "
                     f"| {r['auc_cell']:.3f} | {pr} |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

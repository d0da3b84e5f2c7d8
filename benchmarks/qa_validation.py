"""QA checkpoints on fresh validation episodes, compared on the same episodes.

``mjembodied train`` validates — and keeps the best epoch — on one draw of oracle episodes
(12 a house on 12 validation houses, 139 episodes). A figure on that draw is optimistic: it
picked the epoch, and it is small. This script draws others with the pipeline's own
generator (:func:`simdata.oracle_episodes`, 10 % recovery actions, the answer prior the QA
model was balanced with) under other stream seeds — ``[S, 3, 1, house]``, where the
pipeline's draw is S = 0 — and answers from each episode's last 5 frames with every
checkpoint given: accuracy with its Wilson 95 % CI, by question type, and for each checkpoint
after the first the episodes it gets right where the first gets them wrong and the reverse
(a paired comparison, much tighter than the two CIs).

  python -m benchmarks.qa_validation agents/checkpoints/qa.pt runs/qa/qa.pt   # README figures

Defaults: 36 validation houses (seeds 900–935) × streams 11, 12, 13 × 12 episodes, about
1240 episodes; drawing them takes about 10 min on one core and they are cached (last 5
frames, uint8, about 0.9 GB) in ``--cache``; each checkpoint then takes about 1 min.
"""

from __future__ import annotations

import argparse
import os
from collections import defaultdict
from pathlib import Path

import mjembodied  # noqa: F401  (selects the GL backend: before mujoco is imported)
import numpy as np
import torch
from tqdm import tqdm

from mjembodied.agents import registry
from mjembodied.agents.answerers import frame_rows
from mjembodied.agents.training import simdata
from mjembodied.agents.training.data import FrameKeeper
from mjembodied.agents.training.pipeline import EPISODES, SPLIT_ID
from mjembodied.agents.training.stats import wilson
from mjembodied.env.questions import AnswerPrior

FIELDS = ("question", "answer", "question_type", "house")


def draw(houses: int, streams, prior: AnswerPrior) -> dict:
    """Fresh oracle episodes, made as the pipeline makes its validation episodes but for the
    stream seed: their last 5 frames ``(E, 5, H, W, 3)`` and fields."""
    frames, meta = [], defaultdict(list)
    for seed in tqdm(simdata.split_seeds("val", houses), desc="validation episodes", unit="house"):
        folder = simdata.house_folders([seed])
        for s in streams:
            keep = FrameKeeper()
            eps = simdata.oracle_episodes("eqa", folder, keep, np.random.default_rng([s, 3, SPLIT_ID["val"], seed]),
                                          **EPISODES["eqa"], prior=prior, log=lambda *a: None)
            kept = keep.frames() if eps else None
            for ep in eps:
                frames.append(kept[[ep["start"] + i for i in frame_rows(ep["length"])]])
                for k in FIELDS:
                    meta[k].append(str(ep[k]))
                meta["stream"].append(s)
    return {"frames": np.stack(frames), **{k: np.array(v) for k, v in meta.items()}}


def load_or_draw(path: Path, houses: int, streams, prior) -> dict:
    if path.is_file():
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
        if sorted(set(data["stream"].tolist())) == sorted(streams) and len(set(data["house"].tolist())) == houses:
            return data
        print(f"{path} holds other houses / streams: drawing anew")
    data = draw(houses, streams, prior)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.npz")
    np.savez(tmp, **data)
    os.replace(tmp, path)
    return data


def correct(model, data) -> np.ndarray:
    model.eval()
    out = []
    with torch.no_grad():
        for frames, question, answer in tqdm(list(zip(data["frames"], data["question"], data["answer"])),
                                             desc="answering", unit="episode", leave=False):
            out.append(model.answer(torch.as_tensor(frames), str(question)) == answer)
    return np.array(out)


def _row(name: str, ok: np.ndarray, types: np.ndarray) -> str:
    p, lo, hi = wilson(int(ok.sum()), len(ok))
    by_type = ", ".join(f"{t} {100 * ok[types == t].mean():.1f}" for t in sorted(set(types.tolist())))
    return f"| {name} | {100 * p:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | {by_type} |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", help="QA checkpoint files (the first is the reference)")
    ap.add_argument("--houses", type=int, default=36, help="validation houses (default 36)")
    ap.add_argument("--streams", default="11,12,13", help="stream seeds S of the draws (default 11,12,13)")
    ap.add_argument("--cache", default="runs/qa_validation.npz", help="episode cache file")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    models = [registry.load("qa", p) for p in args.checkpoints]
    prior = AnswerPrior.from_json(models[0].metrics["balancing_prior"])
    streams = [int(s) for s in args.streams.split(",")]
    data = load_or_draw(Path(args.cache), args.houses, streams, prior)
    types = data["question_type"]
    print(f"\n{len(types)} episodes, {args.houses} validation houses, streams {streams}\n")
    print("| checkpoint | accuracy [95 % CI] | by type (%) | vs the first: right where it is wrong / the reverse |")
    print("|---|---|---|---|")
    first = None
    for path, model in zip(args.checkpoints, models):
        ok = correct(model, data)
        first = ok if first is None else first
        paired = f"+{int((ok & ~first).sum())} / −{int((first & ~ok).sum())}" if ok is not first else "—"
        print(f"{_row(path, ok, types)} {paired} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

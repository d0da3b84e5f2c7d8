"""A small fixed evaluation set that the shipped checkpoints must reproduce exactly.

``make_fixed_set(path)`` runs the closed-loop oracle on two shipped evaluation houses
(``eval_10000``, ``eval_10001``: seeds never used in training), keeps the 5 frames each
answerer reads of each EQA / EVR episode (:func:`~mjembodied.agents.answerers.frame_rows`)
and every frame of two EQA episodes (at half resolution, 112²), and stores with them the
outputs of the shipped models (logits and accuracies). ``check_fixed_set(path)`` recomputes
them from the shipped checkpoints and returns the largest deviation per model.

    python -m mjembodied.agents.training.fixed_set tests/agents/data/fixed_set.npz
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

HOUSES = ("eval_10000", "eval_10001")


def _collect(task, per_house, spawn, seed, first=False):
    from mjembodied.houses import path as house_path

    from ..answerers import frame_rows
    from . import simdata
    from .data import FrameKeeper

    keep = FrameKeeper()
    prior = None
    if task == "eqa":
        from .. import registry
        from mjembodied.env.questions import AnswerPrior
        prior = AnswerPrior.from_json(registry.load("qa").metrics["balancing_prior"])
    eps = simdata.oracle_episodes(task, [house_path(h) for h in HOUSES], keep, np.random.default_rng(seed),
                                  spawns=(spawn,), per_house=per_house, prior=prior, log=lambda *a: None)
    frames = keep.frames()
    read = np.stack([frames[[e["start"] + i for i in frame_rows(e["length"], first)]] for e in eps])
    return eps, frames, read


@torch.no_grad()
def outputs(models: dict, data: dict) -> dict:
    """Logits of each model on the fixed set: ``{name: float32 array}``."""
    out = {}
    for name, m in models.items():
        if m.kind == "navigator":
            rows = []
            for s, n, q, acts in zip(data["nav_start"], data["nav_len"], data["nav_question"], data["nav_prev"]):
                rows.append(m.logits(data["nav_frames"][s:s + n], str(q), prev_actions=torch.as_tensor(acts[:n])).numpy())
            out[name] = np.concatenate(rows)
        else:
            key = "evr" if m.kind == "evr" else "qa"
            qs = data[f"{key}_question"]
            boxes = data["evr_box"] if m.uses_box else [None] * len(qs)
            out[name] = np.concatenate([m.logits(f, str(q) if m.uses_question else None, box=b).numpy()
                                        for f, q, b in zip(data[f"{key}_frames"], qs, boxes)])
    return out


def _half(frames: np.ndarray) -> np.ndarray:
    """2×2-average uint8 frames (…, H, W, 3) to half size (keeps the fixture small; the
    models resize every input to 224² themselves)."""
    f = frames.astype(np.float32)
    f = (f[..., 0::2, 0::2, :] + f[..., 1::2, 0::2, :] + f[..., 0::2, 1::2, :] + f[..., 1::2, 1::2, :]) / 4
    return np.round(f).astype(np.uint8)


def make_fixed_set(path, per_house: int = 3) -> Path:
    from .. import registry
    from ..navigators import START

    eqa, frames, last = _collect("eqa", per_house, 10, 0)
    evr, _, evr_last = _collect("evr", per_house, 6, 1, first=True)
    nav_eps = eqa[:2]
    starts, pos = [], 0
    for e in nav_eps:
        starts.append(pos)
        pos += e["length"]
    L = max(e["length"] for e in nav_eps)
    prev = np.full((len(nav_eps), L), START, np.int64)
    for i, e in enumerate(nav_eps):
        prev[i, 1:e["length"]] = e["actions"][:-1]
    data = {"qa_frames": _half(last), "qa_question": np.array([e["question"] for e in eqa]),
            "qa_answer": np.array([e["answer"] for e in eqa]),
            "evr_frames": _half(evr_last), "evr_question": np.array([""] * len(evr)),
            "evr_answer": np.array([e["category"] for e in evr]),
            "evr_box": np.array([e["target_box"] for e in evr], np.float32),
            "nav_frames": _half(np.concatenate([frames[e["start"]:e["start"] + e["length"]] for e in nav_eps])),
            "nav_start": np.array(starts), "nav_len": np.array([e["length"] for e in nav_eps]),
            "nav_question": np.array([e["question"] for e in nav_eps]), "nav_prev": prev,
            "nav_labels": np.concatenate([e["labels"] for e in nav_eps])}
    models = {n: registry.load(n) for n in registry.available() if registry.checkpoint_path(n).is_file()}
    for name, logits in outputs(models, data).items():
        data[f"out_{name}"] = logits.astype(np.float32)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)
    return path


def check_fixed_set(path) -> dict:
    """``{name: (max |logit deviation|, stored accuracy, recomputed accuracy)}``."""
    from .. import registry

    data = dict(np.load(path, allow_pickle=False))
    names = [k[4:] for k in data if k.startswith("out_")]
    got = outputs({n: registry.load(n) for n in names}, data)
    report = {}
    for n in names:
        m = registry.load(n)
        stored, now = data[f"out_{n}"], got[n]
        if m.kind == "navigator":
            truth = data["nav_labels"]
            acc = lambda z: float((z.argmax(1) == truth).mean())  # noqa: E731
        else:
            key = "evr" if m.kind == "evr" else "qa"
            truth = data[f"{key}_answer"]
            acc = lambda z: float(np.mean([m.labels.tokens[i] == t for i, t in zip(z.argmax(1), truth)]))  # noqa: E731
        report[n] = (float(np.abs(stored - now).max()), acc(stored), acc(now))
    return report


if __name__ == "__main__":
    torch.set_num_threads(1)
    p = make_fixed_set(sys.argv[1] if len(sys.argv) > 1 else "tests/agents/data/fixed_set.npz")
    print(p, p.stat().st_size // 1024, "KiB")
    for name, row in check_fixed_set(p).items():
        print(name, row)

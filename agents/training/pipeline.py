"""The training pipeline behind ``mjembodied train``: cached stages over simulator data.

Layout of the data folder::

    houses/<seed>/               generated houses (training and validation seeds)
    encoder_<kind>.pt            pre-trained visual encoder (state dict + history + classes)
    <task>_<split>_<kind>.pt     oracle episodes with cached frozen features (EpisodeSet)
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from mjembodied.render.scene_io import write_atomic

from .. import registry
from ..checkpoint import save_checkpoint
from ..vocab import Vocab
from . import simdata
from .answer_sl import accuracy, train_answerer
from .data import EpisodeSet, FeatureCache
from .nav_bc import train_navigator
from .pretrain import pretrain_encoder

EPOCHS = {"navigator": 40, "qa": 60, "evr": 60, "qa-question-only": 60}
TASK_OF = {"navigator": "eqa", "qa": "eqa", "qa-question-only": "eqa", "evr": "evr"}


class Pipeline:
    def __init__(self, data_dir, train_houses: int = 40, val_houses: int = 6, seed: int = 0,
                 pretrain_epochs: int = 4, pretrain_views: int = 60, log=print):
        self.dir = Path(data_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.n_train, self.n_val, self.seed = train_houses, val_houses, seed
        self.pretrain_epochs, self.pretrain_views = pretrain_epochs, pretrain_views
        self.log = log

    # ---- stages ---------------------------------------------------------------------
    def houses(self, split: str) -> list[Path]:
        seeds = simdata.split_seeds(split, self.n_train if split == "train" else self.n_val)
        return simdata.house_folders(seeds, self.dir / "houses")

    def encoder(self, kind: str) -> dict:
        path = self.dir / f"encoder_{kind}.pt"
        if path.is_file():
            return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]
        t0 = time.time()
        rng = np.random.default_rng([self.seed, 1])
        data = simdata.pretrain_views(self.houses("train"), self.pretrain_views, rng)
        val = simdata.pretrain_views(self.houses("val"), max(8, self.pretrain_views // 4),
                                     np.random.default_rng([self.seed, 2]))
        state, history = pretrain_encoder(kind, data, len(data["classes"]), epochs=self.pretrain_epochs,
                                          seed=self.seed, resume_path=self.dir / f"encoder_{kind}.resume.pt",
                                          val=val, log=self.log)
        blob = {"state_dict": state, "history": history, "classes": list(data["classes"]),
                "seconds": time.time() - t0}
        write_atomic(path, lambda tmp: torch.save(blob, tmp))
        self.log(f"pre-trained {kind} encoder in {time.time() - t0:.0f}s: {history[-1]}")
        return state

    def episodes(self, task: str, split: str, kind: str) -> EpisodeSet:
        path = self.dir / f"{task}_{split}_{kind}.pt"
        if path.is_file():
            return EpisodeSet.load(path)
        cache = FeatureCache.from_state_dicts({kind: self.encoder(kind)})
        rng = np.random.default_rng([self.seed, 3, 0 if split == "train" else 1])
        eps = simdata.oracle_episodes(task, self.houses(split), cache, rng)
        data = EpisodeSet(cache.tensors(), eps)
        data.save(path)
        return data

    # ---- training -------------------------------------------------------------------
    def train(self, name: str, out, epochs: int | None = None) -> dict:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        kind, arch = registry.MODELS[name]
        enc = arch["encoder"]
        task = TASK_OF[kind]
        train, val = self.episodes(task, "train", enc), self.episodes(task, "val", enc)
        words = Vocab.for_words(ep["question"] for ep in train.episodes).tokens
        labels = None
        if kind != "navigator":
            key = "category" if kind == "evr" else "answer"
            labels = sorted({ep[key] for ep in train.episodes})
        torch.manual_seed(self.seed)
        model = registry.build(name, words=words, labels=labels, train_houses=self.n_train,
                               seed=self.seed, encoder_frozen=True)
        model.encoder.load_state_dict(self.encoder(enc))
        epochs = epochs or EPOCHS[kind]
        t0 = time.time()
        resume = out / f"{name}.resume.pt"
        if kind == "navigator":
            history = train_navigator(model, train, val, epochs=epochs, seed=self.seed,
                                      resume_path=resume, log=self.log)
            val_metrics = {k: v for k, v in history[-1].items() if k.startswith("val_")}
        else:
            history = train_answerer(model, train, val, epochs=epochs, seed=self.seed,
                                     resume_path=resume, log=self.log)
            val_metrics = {"val_acc": accuracy(model, val.episodes, val.feats)}
        model.eval()
        metrics = {"val": val_metrics, "train_episodes": len(train), "val_episodes": len(val),
                   "epochs": epochs, "seconds": time.time() - t0}
        ckpt = save_checkpoint(out / f"{name}.pt", model, metrics=metrics)
        (out / "history.json").write_text(json.dumps(history, indent=1))
        return {"model": name, "checkpoint": str(ckpt), "val": val_metrics, "history": history,
                "train_episodes": len(train), "val_episodes": len(val),
                "train_seconds": metrics["seconds"]}

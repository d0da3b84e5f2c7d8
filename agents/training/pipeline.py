"""The training pipeline behind ``mjembodied train``: cached stages over simulator data.

Houses come from the house store (``mjembodied.houses.path``). Layout of the data folder::

    answer_prior.json              EQA answer prior (entropy balancing) of BASE_HOUSES houses
    pretrain_views_<split>_<houses>x<n>.npz  encoder pre-training views, shared by every encoder
    encoder_<kind>-<digest>.pt     pre-trained visual encoder (state dict + history + classes),
                                   named after its pre-training settings
    <task>_<split>-<digest>/       oracle episodes, one shard per house (:mod:`.shards`):
        <house>.pt                 its episodes; <house>.frames its uint8 224×224 RGB frames;
        <house>.<kind>-<weights>[.last5|.first+last5].feats  frozen features of one encoder
                                   (all frames, the last 5, or the first and the last 5),
                                   named after the encoder's weights
    views_<task>_<split>-<digest>/ target-view examples, likewise
    dagger_<model>_<round>_<weights digest>-<digest>/  DAgger episodes driven by that model

Every per-house shard has its own seeded generator (:mod:`.shards`), so ``--workers`` changes
only the speed, never the data; so does ``executor`` (``--executor local|ray``: the shard
workers as local processes or as Ray tasks, on the cluster at ``ray_address`` if given).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
import torch

from mjembodied.io import write_atomic

from .. import registry
from ..answerers import NUM_FRAMES
from ..checkpoint import load_checkpoint, save_checkpoint, state_digest
from ..encoders import ENCODERS, cached_kind, split_feature_kind
from ..vocab import Vocab
from . import simdata
from .answer_sl import accuracy, train_answerer
from .data import EpisodeSet, feature_kind
from .nav_bc import train_navigator
from .nav_rl import finetune
from .pretrain import PRETRAIN_VERSION, pretrain_encoder
from .shards import build_shards, load_shards

EPOCHS = {"navigator": 20, "qa": 60, "evr": 60, "qa-question-only": 60}
# Episodes a house: spawn distances cycled through, share of random (recovery) actions.
EPISODES = {"eqa": {"spawns": (10, 30, 50), "per_house": 12, "noise": 0.1},
            "evr": {"spawns": (6,), "per_house": 12, "noise": 0.0}}
VIEWS_PER_HOUSE = 10
SPLIT_ID = {"train": 0, "val": 1}
# The answer prior comes from the first BASE_HOUSES training houses, the encoder's
# pre-training views from the first --pretrain-houses training and PRETRAIN_VAL_HOUSES
# validation houses (PRETRAIN_VAL_VIEWS each), whatever --train-houses is.
BASE_HOUSES = 40
PRETRAIN_VAL_HOUSES, PRETRAIN_VAL_VIEWS = 12, 15
TASK_OF = {"navigator": "eqa", "qa": "eqa", "qa-question-only": "eqa", "evr": "evr"}
# What the simulator data of a task records changed: 2 = EVR episodes and views carry the
# target's box in the first view (``target_box``).
DATA_VERSION = {"eqa": 1, "evr": 2}


class Pipeline:
    def __init__(self, data_dir, train_houses: int = 120, val_houses: int = 12, seed: int = 0,
                 pretrain_epochs: int = 20, pretrain_views: int = 30, pretrain_houses: int = 120,
                 view_houses: int = 360,
                 color: bool = False, workers: int = 1, log=print, executor: str = "local",
                 ray_address: str | None = None):
        self.dir = Path(data_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.n_train, self.n_val, self.seed = train_houses, val_houses, seed
        self.pretrain_epochs, self.pretrain_views = pretrain_epochs, pretrain_views
        self.pretrain_houses = pretrain_houses
        self.view_houses = view_houses
        self.color = color
        self.workers = max(1, int(workers))
        self.executor, self.ray_address = executor, ray_address  # where the shard workers run
        self.log = log

    # ---- stages ---------------------------------------------------------------------
    def seeds(self, split: str, n: int | None = None) -> list[int]:
        """The first ``n`` (default: ``train_houses`` / ``val_houses``) house seeds of ``split``."""
        return simdata.split_seeds(split, n if n is not None else (self.n_train if split == "train" else self.n_val))

    def houses(self, split: str, n: int | None = None) -> list[Path]:
        return simdata.house_folders(self.seeds(split, n))

    def prior(self):
        """EQA answer prior over the training houses (entropy-balances train, val and test
        questions alike, as EQA-v1 balances over its whole dataset); cached as JSON."""
        from mjembodied.env.questions import AnswerPrior
        path = self.dir / "answer_prior.json"
        if path.is_file():
            return AnswerPrior.from_json(json.loads(path.read_text()))
        prior = simdata.answer_prior(self.houses("train", BASE_HOUSES))
        write_atomic(path, lambda tmp: Path(tmp).write_text(json.dumps(prior.to_json())))
        return prior

    def encoder_path(self, kind: str) -> Path:
        """``encoder_<kind>-<digest>.pt``: the digest covers every pre-training setting, so a
        change of settings (or of :data:`PRETRAIN_VERSION`) never re-uses an old encoder."""
        settings = {"version": PRETRAIN_VERSION, "epochs": self.pretrain_epochs, "views": self.pretrain_views,
                    "seed": self.seed, "houses": [self.pretrain_houses, PRETRAIN_VAL_HOUSES, PRETRAIN_VAL_VIEWS]}
        digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
        return self.dir / f"encoder_{kind.replace('/', '+')}-{digest}.pt"

    def encoder(self, kind: str) -> dict:
        kind = split_feature_kind(kind)[0]
        path = self.encoder_path(kind)
        if path.is_file():
            return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]
        t0 = time.time()
        data, val = self.pretrain_data("train"), self.pretrain_data("val")
        state, history = pretrain_encoder(kind, data, len(data["classes"]), epochs=self.pretrain_epochs,
                                          seed=self.seed, resume_path=path.with_suffix(".resume.pt"),
                                          val=val, log=self.log)
        blob = {"state_dict": state, "history": history, "classes": list(data["classes"]),
                "seconds": time.time() - t0}
        write_atomic(path, lambda tmp: torch.save(blob, tmp))
        self.log(f"pre-trained {kind} encoder in {time.time() - t0:.0f}s: {history[-1]}")
        return state

    def pretrain_data(self, split: str) -> dict:
        """Pre-training views (:func:`simdata.pretrain_views`) of the first
        ``pretrain_houses`` training or ``PRETRAIN_VAL_HOUSES`` validation houses, cached
        (shared by every encoder)."""
        n, per_house = ((self.pretrain_houses, self.pretrain_views) if split == "train"
                        else (PRETRAIN_VAL_HOUSES, PRETRAIN_VAL_VIEWS))
        path = self.dir / f"pretrain_views_{split}_{n}x{per_house}.npz"
        if path.is_file():
            with np.load(path) as z:
                data = {k: z[k] for k in z.files}
            return dict(data, classes=[str(c) for c in data["classes"]], colors=[str(c) for c in data["colors"]])
        data = simdata.pretrain_views(self.houses(split, n), per_house,
                                      np.random.default_rng([self.seed, 1 if split == "train" else 2]))

        def write(tmp):
            with open(tmp, "wb") as f:
                np.savez(f, **data)
        write_atomic(path, write)
        return data

    def _build(self, fn: str, task: str, split: str, name: str, seeds, stream, **kwargs) -> list[Path]:
        return build_shards(fn, task, seeds, self.dir / name, [self.seed, *stream, SPLIT_ID[split]],
                            kwargs, workers=self.workers, desc=name, version=DATA_VERSION[task],
                            executor=self.executor, address=self.ray_address)

    def _load(self, paths, kind: str, last: int | None = None, first: bool = False,
              encoder_state: dict | None = None) -> EpisodeSet:
        state = self.encoder(kind) if encoder_state is None else encoder_state
        return load_shards(paths, kind, state, workers=self.workers, last=last, first=first,
                           executor=self.executor, address=self.ray_address)

    def episode_shards(self, task: str, split: str, cells: int = 0) -> list[Path]:
        """Per-house shards of oracle episodes of ``task`` on ``split`` houses (frames;
        generated on first use under ``<task>_<split>/``); ``cells=G``: the episodes also
        record where the target is in each frame on a G × G grid (other shards: the same
        episodes and frames)."""
        spec = EPISODES[task]
        extra = {"target_cells": cells} if cells else {}
        return self._build("oracle_episodes", task, split, f"{task}_{split}", self.seeds(split), [3],
                           spawns=spec["spawns"], per_house=spec["per_house"], noise=spec["noise"],
                           prior=self.prior() if task == "eqa" else None, **extra)

    def episodes(self, task: str, split: str, kind: str, last: int | None = None,
                 first: bool = False, cells: int = 0, encoder_state: dict | None = None) -> EpisodeSet:
        """Oracle episodes of ``task`` on ``split`` houses with ``kind`` features (of each
        episode's ``last`` frames only, if given, and its first with ``first``: all an
        answerer reads; ``cells``: see :meth:`episode_shards`; ``encoder_state``: another
        encoder's weights than the pipeline's pre-trained one)."""
        return self._load(self.episode_shards(task, split, cells), kind, last, first, encoder_state)

    def view_shards(self, task: str, split: str) -> list[Path]:
        """Per-house shards of target-view answering examples (:func:`simdata.target_views`)
        on ``view_houses`` training houses (a superset of the episode houses) or the
        validation houses."""
        n = self.view_houses if split == "train" else self.n_val
        return self._build("target_views", task, split, f"views_{task}_{split}", self.seeds(split, n), [7],
                           per_house=VIEWS_PER_HOUSE, prior=self.prior() if task == "eqa" else None)

    def views(self, task: str, split: str, kind: str) -> EpisodeSet:
        return self._load(self.view_shards(task, split), kind)

    def dagger(self, model, name: str, round_: int, houses: int, beta: float, cells: int = 0) -> EpisodeSet:
        """Episodes driven by ``model`` on training houses with closed-loop oracle labels
        (``cells``: see :meth:`episode_shards`)."""
        model.eval()
        digest = state_digest(model)[:10]
        extra = {"target_cells": cells} if cells else {}
        paths = self._build("oracle_episodes", "eqa", "train", f"dagger_{name}_{round_}_{digest}",
                            self.seeds("train", houses), [5, round_], spawns=EPISODES["eqa"]["spawns"],
                            per_house=EPISODES["eqa"]["per_house"], policy=model, beta=beta, prior=self.prior(),
                            **extra)
        return self._load(paths, feature_kind(model))

    # ---- training -------------------------------------------------------------------
    def train(self, name: str, out, epochs: int | None = None, dagger_rounds: int = 0,
              dagger_houses: int = 20, dagger_beta: float = 0.3, init_seed: int | None = None,
              look_aux: float = 0.0, rl_iterations: int = 0, init=None, crop_starts: int = 0) -> dict:
        """Train ``name`` into ``out``. ``init_seed`` (default: the pipeline's seed) fixes the
        model's initial weights and batch order only, so other initialisations of one recipe
        train on the same simulator data (the pipeline's ``seed`` draws that data too).
        ``look_aux`` (navigators): weight of the loss that teaches the navigator's look where
        the target is in each frame (its episodes then record that, from segmentation).
        ``crop_starts`` (navigators): that many extra copies of each cloning episode, cut to
        start at a random later frame (:func:`.nav_bc.suffix_crops`).
        ``rl_iterations`` (navigators): rounds of closed-loop RL fine-tuning after the
        cloning (:func:`.nav_rl.finetune`, the QA model's answers in the return); ``init``:
        a checkpoint of ``name`` to fine-tune instead of cloning from scratch (RL only)."""
        seed = self.seed if init_seed is None else int(init_seed)
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        kind, arch = registry.MODELS[name]
        enc = feature_key(name, self.color)
        task = TASK_OF[kind]
        last = None if kind == "navigator" else NUM_FRAMES
        first = bool(arch.get("first_frame"))  # EVR: the spawn view defines the target
        cached = cached_kind(enc, arch.get("tune"))  # the maps before the fine-tuned blocks, if any
        if look_aux and kind != "navigator":
            raise ValueError(f"look_aux trains a navigator's look; {name!r} is a {kind} model")
        if crop_starts and kind != "navigator":
            raise ValueError(f"crop_starts crops navigation episodes; {name!r} is a {kind} model")
        if crop_starts < 0:
            raise ValueError(f"crop_starts must be ≥ 0, got {crop_starts}")
        if crop_starts and init is not None:
            raise ValueError("crop_starts shapes behaviour cloning from scratch; RL fine-tuning (init) does not clone")
        if (rl_iterations or init) and kind != "navigator":
            raise ValueError(f"RL fine-tuning (rl_iterations / init) is for navigators; {name!r} is a {kind} model")
        if init is not None and not rl_iterations:
            raise ValueError("init gives a checkpoint to fine-tune with RL: set rl_iterations too")
        cells = ENCODERS[arch["encoder"]].out_shape[1] if look_aux else 0
        if init is not None:  # its own encoder's features, not the pipeline's encoder
            model, init_metrics = load_checkpoint(init, kind="navigator")
            if model.config["name"] != name:
                raise ValueError(f"init {init} holds a {model.config['name']!r} model, not {name!r}")
            if model.config.get("look_aux", 0) > 0:  # its cloning loss reads the target cells
                cells = ENCODERS[arch["encoder"]].out_shape[1]
        state = model.encoder.state_dict() if init is not None else None
        train = self.episodes(task, "train", cached, last, first, cells, state)
        val = self.episodes(task, "val", cached, last, first, cells, state)
        words = Vocab.for_words(ep["question"] for ep in train.episodes).tokens
        labels = None
        if kind != "navigator":
            key = "category" if kind == "evr" else "answer"
            labels = sorted({ep[key] for ep in train.episodes})
        torch.manual_seed(seed)
        extra = {"look_aux": float(look_aux)} if look_aux else {}
        if crop_starts:
            extra["crop_starts"] = int(crop_starts)
        if init is None:
            model = registry.build(name, words=words, labels=labels, train_houses=self.n_train,
                                   seed=seed, encoder_frozen=True, **extra)
            model.encoder.load_state_dict(self.encoder(enc))
            model.config["pretraining"] = enc
        epochs = epochs or EPOCHS[kind]
        if kind != "navigator":  # answerers also learn from target views on more training houses
            train = train.merged(self.views(task, "train", cached))  # made before the clock starts
        t0 = time.time()
        resume = out / f"{name}.resume.pt"
        if init is not None:  # RL fine-tuning of a finished navigator
            history = []
            val_metrics = dict(init_metrics.get("val", {}), init=str(init))
        elif kind == "navigator":
            phase = train_navigator(model, train, val, epochs=epochs, seed=seed,
                                    resume_path=resume, log=self.log)
            history = list(phase)
            for r in range(dagger_rounds):  # DAgger: aggregate the learner's own states
                train = train.merged(self.dagger(model, name, r, dagger_houses, dagger_beta, cells))
                self.log(f"DAgger round {r + 1}: {len(train)} episodes")
                phase = train_navigator(model, train, val, epochs=max(epochs // 2, 1), seed=seed + r + 1,
                                        resume_path=out / f"{name}.dagger{r}.resume.pt", log=self.log)
                history += [dict(h, dagger_round=r + 1) for h in phase]
            # the weights kept: the best epoch of the last phase (each phase keeps its best)
            kept = max(phase, key=lambda h: h.get("val_plan_acc", 0.0))
            val_metrics = {k: v for k, v in kept.items() if k.startswith("val_")}
            val_metrics.update(epoch=kept["epoch"], dagger_round=dagger_rounds)
        else:
            history = train_answerer(model, train, val, epochs=epochs, seed=seed,
                                     resume_path=resume, log=self.log)
            val_metrics = {"val_acc": accuracy(model, val.episodes, val.feats)}
        if rl_iterations:
            rl = finetune(model, self.houses("train"), rl_iterations, bc_train=train, seed=seed,
                          workers=self.workers, prior=self.prior(), resume_path=out / f"{name}.rl.resume.pt",
                          log=self.log)
            history += [dict(h, phase="rl") for h in rl]
            val_metrics["rl_iterations"] = rl_iterations
        model.eval()
        metrics = {"val": val_metrics, "train_episodes": len(train), "val_episodes": len(val),
                   "dagger_rounds": dagger_rounds,
                   "epochs": epochs, "seconds": time.time() - t0}
        if kind in ("qa", "qa-question-only"):
            metrics["answer_prior"] = answer_prior(train.episodes)
            metrics["balancing_prior"] = self.prior().to_json()
        ckpt = save_checkpoint(out / f"{name}.pt", model, metrics=metrics)
        (out / "history.json").write_text(json.dumps(history, indent=1))
        return {"model": name, "checkpoint": str(ckpt), "val": val_metrics, "history": history,
                "train_episodes": len(train), "val_episodes": len(val),
                "train_seconds": metrics["seconds"]}


def answer_prior(episodes) -> dict:
    """Answer counts of the training episodes by question text, by question type, overall."""
    by_text, by_type, overall = {}, {}, Counter()
    for ep in episodes:
        by_text.setdefault(ep["question"], Counter())[ep["answer"]] += 1
        by_type.setdefault(ep["question_type"], Counter())[ep["answer"]] += 1
        overall[ep["answer"]] += 1
    return {"by_text": {k: dict(v) for k, v in by_text.items()},
            "by_type": {k: dict(v) for k, v in by_type.items()}, "overall": dict(overall)}


def feature_key(name: str, color: bool = False) -> str:
    """Which pre-trained encoder a model uses: the plain one of its architecture, or with
    ``color`` the colour-aware ``ARCH/color`` variant (pre-training also predicts each object
    part's palette colour), which every model of that architecture then shares."""
    return registry.MODELS[name][1]["encoder"] + ("/color" if color else "")

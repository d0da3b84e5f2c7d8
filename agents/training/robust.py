"""Robust fine-tuning of the QA model on perturbed frames: Gaussian-noise training (GT) and
adversarial training (AT), the two defences of Liu et al. (ECCV 2020, Sec. 5.7 and its
supplement: every batch holds each clean example and one perturbed copy of it, in equal
numbers; noise σ = 0.38, adversarial ε = 32/255).

Both perturb the **frames** the model reads (float ``(B, 5, 3, 224, 224)`` in [0, 1]), not
the scene's textures:

* GT: ``clip(x + σ·z, 0, 1)``, ``z ~ N(0, 1)`` per pixel and channel — Hendrycks & Dietterich's
  ``gaussian_noise`` (σ = 0.38 is its severity 5, the paper's source for the figure), which is
  defined on images.
* AT: untargeted L∞ PGD (Madry et al. 2018) on the frames, ``steps`` signed-gradient steps of
  ``alpha`` (default ``2.5·ε / steps``) from a uniform random start in the ε-ball, raising the
  cross-entropy of the true answer, with the model in eval mode. With ``eps_start`` the
  training radius ramps linearly from ``eps_start`` to ``eps`` over the first pass (an ε
  curriculum); validation always attacks at ``eps``. Under MuJoCo's modulate
  shading a texel change of ε moves a textured pixel by at most ε, so this ball contains
  every texture attack of the same ε (and much more: every pixel, also walls). It is a
  documented stand-in for texture PGD through the proxy: the training shards keep frames but
  no camera poses, so the views cannot be re-rendered without re-running every episode;
  measured on 2 shared cores, the proxy's G-buffers of one example's 5 views at 224² cost
  ~0.9 s (and its house's environment ~1.9 s to load) against ~0.19 s for one PGD step on
  the frames, so texture PGD would cost ~2–3× as much per example.

The fine-tuning starts from a trained QA checkpoint (``init``) and trains the whole model
(encoder weights too, its BatchNorm statistics fixed) or its heads only; validating a few
times a pass, it keeps the weights whose perturbed validation accuracy is best among those
that lose at most ``max_clean_drop`` clean validation accuracy against the initial model
(else the best clean ones).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..answerers import NUM_FRAMES
from ..checkpoint import load_checkpoint, save_checkpoint
from .answer_sl import episode_rows
from .data import EpisodeSet
from .loop import permutation, train_epochs

FRAME_SIZE = 224
NAMES = {"noise": "qa-gt", "adversarial": "qa-at"}


@dataclass
class RobustRecipe:
    """How the perturbed half of every batch is made and how the model is tuned.

    ``mode``: ``"noise"`` (GT) or ``"adversarial"`` (AT); ``sigma``: GT's noise std (frame
    units); ``eps`` / ``steps`` / ``alpha``: AT's L∞ radius (in [0, 1] units), PGD steps and
    step size (None: ``2.5·eps/steps``); ``eps_start``: the training radius at the first
    batch, ramped linearly to ``eps`` over the first pass (None: ``eps`` throughout);
    ``share``: weight of the perturbed copies' loss (0.5 = the paper's equal numbers of
    clean and perturbed examples); ``heads_only``: keep the encoder frozen; ``lr``,
    ``weight_decay``, ``batch`` (clean examples a batch; each gets one perturbed copy);
    ``max_clean_drop``: the clean validation accuracy an epoch may
    lose against the initial model and still be kept; ``checks_per_pass``: validations (and
    candidate weights for selection) per pass over the training data."""

    mode: str = "noise"
    sigma: float = 0.38
    eps: float = 32 / 255
    steps: int = 2
    alpha: float | None = None
    eps_start: float | None = None
    share: float = 0.5
    heads_only: bool = False
    lr: float = 1e-4
    weight_decay: float = 1e-4
    batch: int = 8
    max_clean_drop: float = 0.05
    checks_per_pass: int = 4

    def __post_init__(self):
        if self.mode not in NAMES:
            raise ValueError(f"robust training mode must be one of {sorted(NAMES)}, got {self.mode!r}")
        if self.mode == "noise" and not self.sigma > 0:
            raise ValueError(f"Gaussian-noise training needs sigma > 0 (the paper's 0.38), got {self.sigma}")
        if self.mode == "adversarial":
            if not 0 < self.eps <= 1:
                raise ValueError(f"adversarial eps is in [0, 1] frame units (32/255 = {32 / 255:.4f}), got {self.eps}")
            if self.steps < 1:
                raise ValueError(f"adversarial training needs at least one PGD step, got {self.steps}")
            if self.eps_start is not None and not 0 < self.eps_start <= self.eps:
                raise ValueError(f"the curriculum's eps_start must be in (0, eps = {self.eps:.4f}], "
                                 f"got {self.eps_start}")
        if self.checks_per_pass < 1:
            raise ValueError(f"checks_per_pass must be >= 1, got {self.checks_per_pass}")
        if not 0 < self.share <= 1:
            raise ValueError(f"share (the perturbed copies' loss weight) must be in (0, 1], got {self.share}")

    @property
    def step_size(self) -> float:
        return self.alpha if self.alpha is not None else 2.5 * self.eps / self.steps

    def at(self, progress: float) -> "RobustRecipe":
        """The recipe at ``progress`` passes into training: the curriculum's radius (and the
        step size that goes with it) then; itself without a curriculum or after the first
        pass."""
        if self.mode != "adversarial" or self.eps_start is None or progress >= 1:
            return self
        eps = self.eps_start + (self.eps - self.eps_start) * max(float(progress), 0.0)
        alpha = None if self.alpha is None else self.alpha * eps / self.eps
        return replace(self, eps=eps, alpha=alpha, eps_start=None)

    @property
    def name(self) -> str:
        """The model name a checkpoint of this recipe is registered under."""
        return NAMES[self.mode]


# ---- examples over frames ------------------------------------------------------------------
class FrameExamples:
    """Answering examples over the uint8 frames of pipeline shards (:mod:`.shards`): per
    example its 5 frame rows in one shard's ``.frames`` file (memory-mapped, read per batch),
    the question's token ids and the answer's label id (examples whose answer the model does
    not know are dropped)."""

    def __init__(self, model, shard_paths, size: int = FRAME_SIZE):
        self.size = size
        self.maps, self.index, questions, labels, self.episodes = [], [], [], [], []
        for path in shard_paths:
            episodes = EpisodeSet.load(path).episodes
            if not episodes:
                continue
            frames = Path(path).with_suffix(".frames")
            self.maps.append(np.memmap(frames, dtype=np.uint8, mode="r").reshape(-1, size, size, 3))
            for ep in episodes:
                label = model.labels.index.get(ep["answer"], -100)
                if label == -100:
                    continue
                self.index.append((len(self.maps) - 1, episode_rows(ep)))
                questions.append(ep["question"])
                labels.append(label)
                self.episodes.append({k: ep[k] for k in ("question", "answer", "question_type", "house")
                                      if k in ep})
        self.labels = torch.tensor(labels, dtype=torch.long)
        self.tokens = model.words.encode_batch(questions) if questions else torch.zeros(0, 1, dtype=torch.long)

    def __len__(self) -> int:
        return len(self.index)

    def frames(self, idx) -> torch.Tensor:
        """float32 ``(B, 5, 3, H, W)`` in [0, 1] of the examples ``idx``."""
        batch = np.stack([self.maps[s][rows] for s, rows in (self.index[int(i)] for i in idx)])
        return torch.from_numpy(batch).permute(0, 1, 4, 2, 3).float().div_(255.0)

    def digest(self) -> str:
        import hashlib
        import json
        blob = json.dumps([self.episodes, self.labels.tolist()], sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ---- perturbations ---------------------------------------------------------------------------
def gaussian_frames(x: torch.Tensor, sigma: float, gen: torch.Generator) -> torch.Tensor:
    """``clip(x + sigma·z, 0, 1)`` with ``z ~ N(0, 1)`` drawn from ``gen``; any shape."""
    return (x + sigma * torch.randn(x.shape, generator=gen, dtype=x.dtype)).clamp_(0.0, 1.0)


def pgd_frames(model, x: torch.Tensor, tokens: torch.Tensor, labels: torch.Tensor, eps: float,
               steps: int, alpha: float, gen: torch.Generator, random_start: bool = True) -> torch.Tensor:
    """L∞ PGD on frames ``x`` ``(B, 5, 3, H, W)`` in [0, 1] raising the cross-entropy of
    ``labels`` ``(B,)`` (questions ``tokens`` ``(B, L)``): ``steps`` signed-gradient steps of
    ``alpha``, each projected into the ``eps`` ball around ``x`` and [0, 1]. The model runs in
    eval mode (restored after); parameter gradients are not touched. Returns the detached
    perturbed frames."""
    was_training = model.training
    model.eval()
    try:
        adv = x.clone()
        if random_start:
            adv = (adv + (torch.rand(x.shape, generator=gen) * 2 - 1) * eps).clamp_(0.0, 1.0)
        for _ in range(steps):
            adv.requires_grad_(True)
            loss = F.cross_entropy(model.logits(adv, tokens), labels, reduction="sum")
            grad, = torch.autograd.grad(loss, adv)
            with torch.no_grad():
                adv = adv + alpha * grad.sign()
                adv = torch.min(torch.max(adv, x - eps), x + eps).clamp_(0.0, 1.0)
        return adv.detach()
    finally:
        model.train(was_training)


def perturb(model, recipe: RobustRecipe, x, tokens, labels, gen: torch.Generator) -> torch.Tensor:
    """The recipe's perturbed copy of the frames ``x`` ``(B, 5, 3, H, W)``."""
    if recipe.mode == "noise":
        return gaussian_frames(x, recipe.sigma, gen)
    return pgd_frames(model, x, tokens, labels, recipe.eps, recipe.steps, recipe.step_size, gen)


# ---- training --------------------------------------------------------------------------------
def prepare(model, heads_only: bool = False) -> list[torch.nn.Parameter]:
    """Make ``model`` trainable for fine-tuning: its heads, and unless ``heads_only`` the
    encoder's weights too (BatchNorm statistics stay fixed: the encoder stays in eval mode).
    Lays the encoder out channels-last (the same values; 1.5–2× faster 5×5 convolutions on
    CPU). Returns the parameters to optimise."""
    model.freeze_encoder()
    if not heads_only:
        for p in model.encoder.parameters():
            p.requires_grad_(True)
    model.encoder.to(memory_format=torch.channels_last)
    return [p for p in model.parameters() if p.requires_grad]


def accuracies(model, data: FrameExamples, recipe: RobustRecipe, seed: int = 0, batch: int = 16) -> dict:
    """Clean and perturbed (the recipe's perturbation, seeded by ``seed``) accuracy of
    ``model`` on ``data``: ``{"val_acc", "val_perturbed_acc"}``."""
    gen = torch.Generator().manual_seed(int(seed))
    model.eval()
    clean = perturbed = 0
    for i in range(0, len(data), batch):
        idx = range(i, min(i + batch, len(data)))
        x, tokens, y = data.frames(idx), data.tokens[list(idx)], data.labels[list(idx)]
        with torch.no_grad():
            clean += int((model.logits(x, tokens).argmax(1) == y).sum())
        with torch.enable_grad():
            xp = perturb(model, recipe, x, tokens, y, gen)
        with torch.no_grad():
            perturbed += int((model.logits(xp, tokens).argmax(1) == y).sum())
    n = max(len(data), 1)
    return {"val_acc": clean / n, "val_perturbed_acc": perturbed / n}


def selection_score(stats: dict, floor: float) -> float:
    """What epoch selection maximises: the perturbed validation accuracy while the clean one
    stays at or above ``floor``, else (always ranked below) the clean accuracy − 1."""
    if stats["val_acc"] >= floor - 1e-9:
        return stats["val_perturbed_acc"]
    return stats["val_acc"] - 1.0


def finetune(model, train: FrameExamples, val: FrameExamples | None, recipe: RobustRecipe,
             passes: int = 1, seed: int = 0, resume_path=None, log=print) -> dict:
    """Fine-tune ``model`` in place on ``train`` with ``recipe`` (each batch: the clean
    examples and their perturbed copies, loss ``(1 − share)·CE(clean) + share·CE(perturbed)``)
    for ``passes`` passes over the data, each cut into ``recipe.checks_per_pass`` rounds
    (the loop's "epochs") after each of which ``val`` is checked; the model ends with the
    weights of the round :func:`selection_score` ranks best. Every random draw of round ``r``
    comes from ``torch.Generator(seed·1000 + r)`` (dropout: the loop's per-round seed), the
    order of pass ``p`` from :func:`permutation` ``(seed, p)``; resumable from
    ``resume_path`` after any round. Returns ``{"history", "init": initial validation
    accuracies, "seconds", "cpu_seconds"}``."""
    params = prepare(model, recipe.heads_only)
    opt = torch.optim.Adam(params, lr=recipe.lr, weight_decay=recipe.weight_decay)
    init = accuracies(model, val, recipe, seed) if val is not None and len(val) else None
    if init is not None:
        log(f"initial model: clean val {init['val_acc']:.3f}, perturbed val {init['val_perturbed_acc']:.3f}")
    floor = (init["val_acc"] - recipe.max_clean_drop) if init is not None else 0.0

    chunks = recipe.checks_per_pass

    def epoch_fn(epoch):
        gen = torch.Generator().manual_seed(seed * 1000 + epoch)
        order = permutation(len(train), seed, epoch // chunks)
        part = epoch % chunks
        order = order[part * len(order) // chunks:(part + 1) * len(order) // chunks]
        tot = clean_ok = pert_ok = 0.0
        t0 = time.time()
        for i in range(0, len(order), recipe.batch):
            idx = order[i:i + recipe.batch]
            x, tokens, y = train.frames(idx), train.tokens[idx], train.labels[idx]
            now = recipe.at((epoch + i / max(len(order), 1)) / chunks)
            xp = perturb(model, now, x, tokens, y, gen)
            logits = model.logits(torch.cat([x, xp]), torch.cat([tokens, tokens]))
            lc, lp = logits[:len(idx)], logits[len(idx):]
            loss = (1 - recipe.share) * F.cross_entropy(lc, y) + recipe.share * F.cross_entropy(lp, y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
            clean_ok += int((lc.argmax(1) == y).sum())
            pert_ok += int((lp.argmax(1) == y).sum())
        n = max(len(order), 1)
        return {"loss": tot / n, "train_acc": clean_ok / n, "train_perturbed_acc": pert_ok / n,
                "round_seconds": time.time() - t0, "pass": epoch // chunks + 1}

    def eval_fn():
        stats = accuracies(model, val, recipe, seed)
        stats["select"] = selection_score(stats, floor)
        return stats

    t0, c0 = time.time(), time.process_time()
    history = train_epochs(model, opt, epoch_fn, passes * chunks, seed, resume_path, desc=f"train {recipe.name}",
                           eval_fn=eval_fn if val is not None and len(val) else None, log=log,
                           select="select" if val is not None and len(val) else None,
                           fingerprint=f"{recipe}|{train.digest()}")
    model.encoder.to(memory_format=torch.contiguous_format)
    model.eval()
    return {"history": history, "init": init, "seconds": time.time() - t0, "cpu_seconds": time.process_time() - c0}


def train_robust(pipe, init, out, recipe: RobustRecipe, passes: int = 1, seed: int = 0, log=print) -> dict:
    """``mjembodied train qa --noise-sigma S | --adversarial``: fine-tune the QA checkpoint
    ``init`` with ``recipe`` on the pipeline ``pipe``'s oracle episodes of its training houses
    and target views of its view houses (generated and cached as for ``train qa``; no
    features are encoded), validating on its validation houses' episodes. Writes
    ``out/<qa-gt|qa-at>.pt`` (config name = the recipe's model name; the init's answer
    priors kept, so it is a drop-in for ``qa``) and ``out/history.json``."""
    import json
    model, init_metrics = load_checkpoint(init, kind="qa")
    if model.config.get("name") != "qa":
        raise ValueError(f"--init {init} holds a {model.config.get('name')!r} model; robust training "
                         "fine-tunes a QA model (e.g. agents/checkpoints/qa.pt)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    train = FrameExamples(model, pipe.episode_shards("eqa", "train") + pipe.view_shards("eqa", "train"))
    val = FrameExamples(model, pipe.episode_shards("eqa", "val"))
    log(f"{recipe.name}: {len(train)} training examples, {len(val)} validation episodes")
    torch.manual_seed(seed)
    model.config = dict(model.config, name=recipe.name, robust=asdict(recipe), init=str(init), seed=int(seed))
    run = finetune(model, train, val, recipe, passes=passes, seed=seed,
                   resume_path=out / f"{recipe.name}.resume.pt", log=log)
    history = run["history"]
    kept = max(history, key=lambda h: h.get("select", float("-inf"))) if history else {}
    val_metrics = {k: v for k, v in kept.items() if k.startswith("val_")}
    val_metrics.update(round=kept.get("epoch"), init_val_acc=(run["init"] or {}).get("val_acc"),
                       init_val_perturbed_acc=(run["init"] or {}).get("val_perturbed_acc"))
    metrics = {"val": val_metrics, "train_episodes": len(train), "val_episodes": len(val), "passes": passes,
               "seconds": run["seconds"], "cpu_seconds": run["cpu_seconds"], "recipe": asdict(recipe), "init": str(init),
               "init_val": init_metrics.get("val", {})}
    for key in ("answer_prior", "balancing_prior"):  # the benchmarks read them, as for qa
        if key in init_metrics:
            metrics[key] = init_metrics[key]
    ckpt = save_checkpoint(out / f"{recipe.name}.pt", model, metrics=metrics)
    (out / "history.json").write_text(json.dumps(history, indent=1))
    return {"model": recipe.name, "checkpoint": str(ckpt), "val": val_metrics, "history": history,
            "init": run["init"], "train_episodes": len(train), "val_episodes": len(val),
            "train_seconds": run["seconds"], "train_cpu_seconds": run["cpu_seconds"]}

"""Behaviour cloning of the navigators from oracle episodes (cached frozen features).

The oracle's per-frame actions are cut into planner steps and controller decisions exactly
as the hierarchical model executes them (:func:`planner_targets`): a planner step at every
turn / stop and at the start of each run of ≤ 5 forwards; a controller decision after every
forward of a run but the 5th (repeat = 1, hand back = 0). In DAgger / recovery episodes,
where the executed run went on against the oracle, the planner also learns the oracle's
action at that frame.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from ..navigators import FORWARD, MAX_FORWARD, START, STOP
from .data import feature_kind
from .loop import fingerprint, permutation, train_epochs


def planner_targets(actions: list[int], labels: list[int] | None = None):
    """→ (planner steps ``[(frame, prev_action, target)]``, controller decisions
    ``[(frame, planner_step_index, repeat)]``) for one episode.

    ``actions``: the executed action at each frame (segmenting the episode as the model
    executes it); ``labels``: the oracle's action at each frame (default: ``actions``) — the
    planner targets, and the controller's (repeat iff the oracle says forward). Where the
    executed run went on forward against the oracle (DAgger, recovery noise) the planner also
    gets a step at that frame with the oracle's action — the turn or stop it would have had
    to choose once the controller handed back."""
    labels = actions if labels is None else labels
    steps, ctrl, t, prev = [], [], 0, START
    while t < len(actions):
        a = actions[t]
        steps.append((t, prev, labels[t]))
        if a == FORWARD:
            run = 1
            while t + run < len(actions) and actions[t + run] == FORWARD and run < MAX_FORWARD:
                run += 1
            step = len(steps) - 1
            for j in range(1, run):
                ctrl.append((t + j, step, int(labels[t + j] == FORWARD)))
                if labels[t + j] != FORWARD:  # the controller should have handed back here:
                    steps.append((t + j, FORWARD, labels[t + j]))  # what the planner should do
            if run < MAX_FORWARD and t + run < len(actions):
                ctrl.append((t + run, step, int(labels[t + run] == FORWARD)))
            t += run
        else:
            t += 1
        prev = a
        if a == STOP:
            break
    return steps, ctrl


FULL_COVER = 0.25  # share of a cell's pixels from which it counts as fully on the target
LOOK_POS_WEIGHT = 4.0  # target cells are ~5 % of all: weight them up in the look loss


def cell_targets(cells: list, frames, n_cells: int) -> torch.Tensor:
    """Per-cell detection targets ``(len(frames), n_cells)`` in [0, 1] of an episode's
    ``frames`` from its ``target_cells`` (per frame ``[cell, coverage 0–255]`` pairs, see
    :func:`~mjembodied.agents.training.simdata.target_cells`): a cell counts fully from
    :data:`FULL_COVER` of its pixels on, proportionally below."""
    out = torch.zeros(len(frames), n_cells)
    for i, t in enumerate(frames):
        for c, cover in cells[t]:
            out[i, c] = min(1.0, cover / 255 / FULL_COVER)
    return out


def suffix_crops(episodes: list[dict], per_episode: int, seed: int) -> list[dict]:
    """``per_episode`` copies of each episode cut to start at a later frame, drawn uniformly
    (at least one action before the stop is kept). A suffix of an oracle / DAgger episode is
    an episode from a nearer spawn with the same per-frame oracle labels, so a planner with
    memory learns to stop where the target is rather than after the episode lengths of the
    T₋10 / T₋30 / T₋50 spawns it was trained on. Deterministic under ``seed``."""
    rng, out = np.random.default_rng([int(seed), 7919]), []
    for ep in episodes:
        n = len(ep["actions"])
        for _ in range(per_episode if n >= 3 else 0):
            k = int(rng.integers(1, n - 1))
            crop = dict(ep, actions=ep["actions"][k:], start=ep["start"] + k, length=ep["length"] - k,
                        spawn_steps=None, crop=k)
            if "labels" in ep:
                crop["labels"] = ep["labels"][k:]
            if "target_cells" in ep:
                crop["target_cells"] = ep["target_cells"][k:]
            out.append(crop)
    return out


def _reactive_targets(actions, labels=None):
    labels = actions if labels is None else labels
    return [(t, START, labels[t]) for t in range(len(actions))], []


class _Batcher:
    """Batches of episodes → the planner and controller losses. Each episode's targets are
    index tensors built once; only real planner steps are embedded (a batch's padding,
    about half its steps, is not), and the padded sequence runs through the fused planner
    (:meth:`~mjembodied.agents.navigators.Navigator.planner_sequence`)."""

    def __init__(self, model, episodes, feats):
        self.model, self.eps, self.feats = model, episodes, feats
        targets = _reactive_targets if model.memory == "none" else planner_targets
        self.targets = [targets(ep["actions"], ep.get("labels")) for ep in episodes]
        self.look_aux = float(model.config.get("look_aux", 0.0))
        if self.look_aux > 0 and any("target_cells" not in ep for ep in episodes):
            raise ValueError("look_aux needs episodes that record target_cells "
                             "(simdata.oracle_episodes(..., target_cells=GRID))")
        n_cells = model.look.shape[1] * model.look.shape[2]
        self.steps, self.ctrl, self.cells = [], [], []
        for (steps, ctrl), ep in zip(self.targets, episodes):
            t, pa, a = (torch.tensor(c, dtype=torch.long).reshape(-1) for c in zip(*steps))
            self.steps.append((t + ep["start"], pa, a))  # (frame row, previous action, target)
            if self.look_aux > 0:  # where the target is in each planner step's frame
                self.cells.append(cell_targets(ep["target_cells"], t.tolist(), n_cells))
            if ctrl:  # (frame row, planner step, repeat) of each controller decision
                f, p, y = (torch.tensor(c, dtype=torch.long) for c in zip(*ctrl))
                self.ctrl.append((f + ep["start"], p, y))
            else:
                self.ctrl.append(None)

    def loss(self, idx, weights):
        m = self.model
        eps, steps = [self.eps[i] for i in idx], [self.steps[i] for i in idx]
        q = m.question(m.words.encode_batch([ep["question"] for ep in eps]))
        logits, hs, (rows, cols), scores = planner_pass(m, self.feats, q, [s[:2] for s in steps])
        target = torch.full(logits.shape[:2], -100, dtype=torch.long)
        target[rows, cols] = torch.cat([s[2] for s in steps])
        l_plan = F.cross_entropy(logits.reshape(-1, 4), target.reshape(-1), weight=weights, ignore_index=-100)
        valid = target != -100
        stats = {"plan_correct": int(((logits.argmax(-1) == target) & valid).sum()), "plan_n": int(valid.sum())}
        if self.look_aux > 0:
            l_look = look_loss(m, scores, torch.cat([self.cells[i] for i in idx]))
            stats.update(look_loss=float(l_look.detach()) * len(rows), look_n=len(rows))
            l_plan = l_plan + self.look_aux * l_look
        ctrl = [(b, c) for b, c in enumerate(self.ctrl[i] for i in idx) if c is not None]
        if not ctrl:
            return l_plan, stats
        rb = torch.cat([torch.full_like(c[0], b) for b, c in ctrl])
        rf, rp, ry = (torch.cat([c[k] for _, c in ctrl]) for k in range(3))
        c_logits = controller_pass(m, self.feats, q, hs, rb, rf, rp)
        l_ctrl = F.cross_entropy(c_logits, ry)
        stats.update(ctrl_correct=int((c_logits.argmax(1) == ry).sum()), ctrl_n=len(ry))
        return l_plan + l_ctrl, stats


def planner_pass(model, feats, q, steps):
    """The teacher-forced planner over a batch of episodes' planner steps: ``steps`` per
    episode a (feature rows, previous actions) pair of long tensors; ``feats`` the flat
    features those rows index, ``q`` the episodes' question encodings ``(B, Q)`` → (logits
    ``(B, P, 4)`` padded to the longest episode, planner outputs ``(B, P, ·)``, the
    ``(rows, cols)`` of the real steps in step order, the look's cell scores of those)."""
    B, lengths = len(steps), torch.tensor([len(s[0]) for s in steps])
    P = int(lengths.max())
    rows = torch.repeat_interleave(torch.arange(B), lengths)  # (b, p) of every real step
    cols = torch.cat([torch.arange(n) for n in lengths.tolist()])
    prev = torch.full((B, P), START, dtype=torch.long)
    prev[rows, cols] = torch.cat([s[1] for s in steps])
    real, scores = model.image(feats[torch.cat([s[0] for s in steps])].float(), q[rows], with_scores=True)
    img = real.new_zeros(B, P, real.shape[1]).index_put((rows, cols), real)
    logits, hs = model.planner_sequence(img, q, prev)
    return logits, hs, (rows, cols), scores


def controller_pass(model, feats, q, hs, b, rows, steps) -> torch.Tensor:
    """Controller logits ``(n, 2)`` at feature ``rows`` of episodes ``b``, each continuing
    the forward of planner step ``steps`` (indices into :func:`planner_pass`'s ``hs``)."""
    return model.controller_logits(model.image(feats[rows].float(), q[b]), torch.full_like(b, FORWARD), hs[b, steps])


def look_loss(model, scores: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of the look's cell scores (+ its bias) as per-cell detection
    logits against the targets' cell coverage (:func:`cell_targets`)."""
    pos_weight = torch.tensor(LOOK_POS_WEIGHT)
    return F.binary_cross_entropy_with_logits(scores + model.look_bias, cells, pos_weight=pos_weight)


def action_weights(batcher) -> torch.Tensor:
    counts = torch.ones(4)
    for steps, _ in batcher.targets:
        for _, _, a in steps:
            counts[a] += 1
    w = (counts.sum() / counts).sqrt()
    return w / w.mean()


def train_navigator(model, train, val=None, epochs: int = 30, batch: int = 16, lr: float = 1e-3,
                    seed: int = 0, resume_path=None, log=print):
    """Behaviour-clone ``model`` (a :class:`~mjembodied.agents.Navigator` with a pre-trained,
    frozen encoder) on the :class:`EpisodeSet` ``train`` (plus its config's ``crop_starts``
    :func:`suffix_crops` of each episode); returns the history."""
    kind = feature_kind(model)
    model.freeze_encoder()
    crops = suffix_crops(train.episodes, int(model.config.get("crop_starts", 0)), seed)
    tr = _Batcher(model, train.episodes + crops, train.feats[kind])
    weights = action_weights(tr)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=lr)

    def epoch_fn(epoch):
        order, tot, agg = permutation(len(tr.eps), seed, epoch).tolist(), 0.0, {}
        for i in range(0, len(order), batch):
            loss, stats = tr.loss(order[i:i + batch], weights)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 5.0)
            opt.step()
            tot += float(loss.detach()) * len(order[i:i + batch])
            for k, v in stats.items():
                agg[k] = agg.get(k, 0) + v
        return {"loss": tot / len(order), **_accuracies(agg, "train")}

    def eval_fn():
        va, agg = _Batcher(model, val.episodes, val.feats[kind]), {}
        for i in range(0, len(va.eps), 64):
            _, stats = va.loss(list(range(i, min(i + 64, len(va.eps)))), weights)
            for k, v in stats.items():
                agg[k] = agg.get(k, 0) + v
        return _accuracies(agg, "val")

    return train_epochs(model, opt, epoch_fn, epochs, seed, resume_path, desc=f"bc {model.config['name']}",
                        eval_fn=eval_fn if val is not None and len(val) else None, log=log,
                        select="val_plan_acc" if val is not None and len(val) else None,
                        fingerprint=fingerprint(model, train))


def _accuracies(agg, prefix):
    out = {f"{prefix}_plan_acc": agg.get("plan_correct", 0) / max(agg.get("plan_n", 0), 1)}
    if agg.get("ctrl_n"):
        out[f"{prefix}_ctrl_acc"] = agg["ctrl_correct"] / agg["ctrl_n"]
    if agg.get("look_n"):
        out[f"{prefix}_look_loss"] = agg["look_loss"] / agg["look_n"]
    return out

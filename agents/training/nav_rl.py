"""Closed-loop policy-gradient fine-tuning of a navigator (PACMAN-RL+Q, Das et al. 2018 §4.2).

Behaviour cloning teaches each step given the oracle's past; it never sees what its own
choices lead to, above all where it stops. This phase drives the navigator with its own
stochastic policy (:meth:`~mjembodied.agents.navigators.Navigator.act` with ``sample``) on
training houses and raises the probability of the decisions of rollouts that ended well:

- **return** of a rollout: ``−d_T`` (geodesic metres to the target's viewing area, the
  metric) ``+ QA_BONUS`` if the QA model answers right from its last 5 frames (the "+Q")
  ``− NO_STOP_PENALTY`` if the step limit ended it;
- **group baseline** (no critic): :data:`GROUP` rollouts start from the same spawn (the
  environment's random state is replayed); a rollout's advantage is its return minus their
  mean, divided by the iteration's standard deviation of advantages;
- **update**: the clipped surrogate objective (PPO) over the recorded decisions, planner and
  controller alike, plus a behaviour-cloning loss on oracle episodes that keeps the policy
  near what it learned.

Each house's rollouts come from one worker process with its own generator
``default_rng([seed, iteration, house])``: results do not depend on ``workers``; after every
iteration model, optimizer and history go atomically to ``resume_path``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mjembodied.bench.executor import LocalExecutor
from mjembodied.io import write_atomic
from mjembodied.nav.world import SpawnError

from mjembodied.episode import ModelAgent, run_episode

from .nav_bc import _Batcher, action_weights, controller_pass, planner_pass

GROUP = 4                 # rollouts per start
STARTS_PER_HOUSE = 6      # spawns a house per iteration (cycling T-10 / T-30 / T-50)
QA_BONUS = 1.0            # return for a right answer, in metres of d_T
NO_STOP_PENALTY = 1.0     # return lost when the step limit ends the rollout
CLIP, ENTROPY, BC_WEIGHT = 0.2, 0.01, 0.2
TEMPERATURE = 0.5         # sampling temperature of the rollouts (and of the log-probs)
SPAWNS = (10, 30, 50)


def rollout(env, policy, rng: np.random.Generator, answerer=None, max_steps: int = 100) -> dict:
    """One episode of ``env`` (reset here, by :func:`mjembodied.episode.run_episode`)
    driven by ``policy`` sampling with ``rng``: its features, decisions, outcome (``d_0``,
    ``d_T``, ``stopped``, ``correct``) and return. ``plan``: ``(frame, previous action,
    action, log-prob)`` per planner step; ``ctrl``: ``(frame, planner step, repeat,
    log-prob)`` per controller decision (the planner step whose forward it continues)."""
    feats, plan, ctrl = [], [], []

    def record(state):
        t = len(feats)
        feats.append(state["features"])
        for kind, *rest in state["decisions"]:
            if kind == "plan":
                plan.append((t, *rest))
            else:
                ctrl.append((t, len(plan) - 1, *rest))
    r = run_episode(env, ModelAgent(policy, answerer), max_steps=max_steps, on_step=record,
                    act_kwargs={"sample": rng, "temperature": TEMPERATURE}).record
    correct = r["correct"] if answerer is not None else None
    ret = -r["d_T"] + QA_BONUS * bool(correct) - NO_STOP_PENALTY * (not r["stopped"])
    return {"feats": torch.cat(feats).half(), "question": r["question"] or "", "plan": plan, "ctrl": ctrl,
            "d_0": r["d_0"], "d_T": r["d_T"], "stopped": r["stopped"], "correct": correct, "return": ret,
            "spawn_steps": r["spawn_steps"]}


_WORKER_MODELS: dict = {}


def _house_rollouts(job: dict) -> list[list[dict]]:
    """Worker: ``job["starts"]`` groups of :data:`GROUP` rollouts in one house."""
    from . import simdata
    policy = job["policy"]
    answerer = None
    if job.get("answerer"):
        if job["answerer"] not in _WORKER_MODELS:
            from .. import load
            _WORKER_MODELS[job["answerer"]] = load(job["answerer"])
        answerer = _WORKER_MODELS[job["answerer"]]
    rng = np.random.default_rng(job["stream"])
    env = simdata._env("eqa", job["folder"], int(rng.integers(2 ** 31)), SPAWNS[0], job.get("prior"))
    groups = []
    try:
        for k in range(job["starts"]):
            env.task.spawn_steps = SPAWNS[k % len(SPAWNS)]
            start = env.random_state.get_state()
            group = []
            for _ in range(job["group"]):
                env.random_state.set_state(start)  # the same spawn and question each time
                try:
                    group.append(rollout(env, policy, rng, answerer, job["max_steps"]))
                except SpawnError:  # no target this far away in this house
                    break
            if len(group) == job["group"]:
                groups.append(group)
    finally:
        env.close()
    return groups


def _map(pool, jobs: list[dict]) -> list:
    """``_house_rollouts`` of every job, in job order (the advantages and the PPO batches
    follow it), on ``pool`` (a LocalExecutor) or in this process when None."""
    if pool is None:
        return [_house_rollouts(j) for j in jobs]
    out = [None] * len(jobs)
    for spec, res in pool.imap(_house_rollouts, [dict(j, index=k) for k, j in enumerate(jobs)]):
        out[spec["index"]] = res
    return out


def advantages(groups: list[list[dict]]) -> list[float]:
    """Per rollout (groups flattened): return − its group's mean, over the std of all."""
    adv = [r["return"] - float(np.mean([g["return"] for g in group])) for group in groups for r in group]
    scale = float(np.std(adv)) + 1e-6
    return [a / scale for a in adv]


def decision_logps(model, rollouts: list[dict]):
    """Log-probabilities and entropies (with gradients) of every recorded decision, by the
    cloning's teacher-forced passes → ``(logp, old logp, rollout index, entropy)`` tensors
    over all decisions (planner steps, then controller decisions)."""
    offsets = np.cumsum([0] + [len(r["feats"]) for r in rollouts])
    feats = torch.cat([r["feats"] for r in rollouts])
    q = model.question(model.words.encode_batch([r["question"] for r in rollouts]))
    plans = [torch.tensor([p[:3] for p in r["plan"]], dtype=torch.long).reshape(-1, 3) for r in rollouts]
    logits, hs, (rows, cols), _ = planner_pass(model, feats, q, [(p[:, 0] + int(o), p[:, 1])
                                                                   for p, o in zip(plans, offsets)])
    parts = [(logits[rows, cols], torch.cat([p[:, 2] for p in plans]),
              [p[3] for r in rollouts for p in r["plan"]], rows)]
    ctrl = [(b, c) for b, r in enumerate(rollouts) for c in r["ctrl"]]
    if ctrl and hs is not None:
        cb = torch.tensor([b for b, _ in ctrl])
        ct = torch.tensor([c[0] + int(offsets[b]) for b, c in ctrl])
        c_logits = controller_pass(model, feats, q, hs, cb, ct, torch.tensor([c[1] for _, c in ctrl]))
        parts.append((c_logits, torch.tensor([c[2] for _, c in ctrl]), [c[3] for _, c in ctrl], cb))
    logp, old, owner, ent = [], [], [], []
    for lg, chosen, lp_old, who in parts:
        lp = torch.log_softmax(lg / TEMPERATURE, 1)
        logp.append(lp.gather(1, chosen[:, None])[:, 0])
        ent.append(-(lp.exp() * lp).sum(1))
        old.append(torch.tensor(lp_old, dtype=torch.float32))
        owner.append(who)
    return torch.cat(logp), torch.cat(old), torch.cat(owner), torch.cat(ent)


def ppo_loss(model, rollouts: list[dict], adv: list[float]) -> torch.Tensor:
    logp, old, owner, ent = decision_logps(model, rollouts)
    a = torch.tensor(adv, dtype=torch.float32)[owner]
    ratio = torch.exp(logp - old)
    surrogate = torch.min(ratio * a, ratio.clamp(1 - CLIP, 1 + CLIP) * a)
    return -surrogate.mean() - ENTROPY * ent.mean()


def summary(groups) -> dict:
    rs = [r for g in groups for r in g]
    out = {"rollouts": len(rs), "return": float(np.mean([r["return"] for r in rs])),
           "stop_rate": float(np.mean([r["stopped"] for r in rs]))}
    for sp in SPAWNS:
        d = [r["d_T"] for r in rs if r["spawn_steps"] == sp]
        if d:
            out[f"d_T{sp}"] = float(np.mean(d))
    acc = [r["correct"] for r in rs if r["correct"] is not None]
    if acc:
        out["qa"] = float(np.mean(acc))
    return out


def finetune(model, houses, iterations: int, bc_train=None, houses_per_iter: int = 8,
             lr: float = 3e-4, epochs: int = 4, batch: int = 48, seed: int = 0, workers: int = 1,
             answerer: str | None = "qa", prior=None, max_steps: int = 100, resume_path=None,
             log=print) -> list[dict]:
    """Fine-tune ``model`` (a navigator over a frozen encoder) for ``iterations`` rounds of
    closed-loop rollouts in ``houses`` (folders; ``houses_per_iter`` drawn per round) and PPO updates; ``bc_train`` (an :class:`EpisodeSet` of oracle episodes with the
    model's features) adds the behaviour-cloning loss. Returns the per-iteration history."""
    from .data import feature_kind
    model.freeze_encoder()
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=lr)
    history, start = [], 0
    resume_path = Path(resume_path) if resume_path else None
    if resume_path is not None and resume_path.is_file():
        blob = torch.load(resume_path, map_location="cpu", weights_only=True)
        if blob.get("iterations") == iterations and blob.get("seed") == seed:
            model.load_state_dict(blob["model"])
            opt.load_state_dict(blob["optimizer"])
            history, start = list(blob["history"]), int(blob["iteration"])
            log(f"rl: resuming from {resume_path} after iteration {start}/{iterations}")
    bc = weights = None
    if bc_train is not None and BC_WEIGHT > 0:
        bc = _Batcher(model, bc_train.episodes, bc_train.feats[feature_kind(model)])
        weights = action_weights(bc)
    houses = [str(h) for h in houses]
    # the benchmark's execution layer; one pool for the whole run, so each worker loads the
    # answerer once (_WORKER_MODELS), and a worker that dies is replaced and its house re-run
    pool = LocalExecutor(workers=workers, threads=1, keep_open=True) if workers > 1 else None
    bar = tqdm(range(start, iterations), desc=f"rl {model.config['name']}", unit="iter",
               initial=start, total=iterations, leave=False)
    try:
        for it in bar:
            t0 = time.time()
            rng = np.random.default_rng([seed, it])
            picked = rng.choice(len(houses), size=min(houses_per_iter, len(houses)), replace=False)
            model.eval()
            jobs = [{"folder": houses[i], "policy": model, "answerer": answerer, "prior": prior,
                     "stream": [seed, it, int(i)], "starts": STARTS_PER_HOUSE, "group": GROUP,
                     "max_steps": max_steps} for i in picked]
            results = _map(pool, jobs)
            groups = [g for res in results for g in res]
            adv = advantages(groups)
            rollouts = [r for g in groups for r in g]
            stats = summary(groups)
            order_rng = torch.Generator().manual_seed(seed * 1000 + it)
            for _ in range(epochs):
                order = torch.randperm(len(rollouts), generator=order_rng).tolist()
                for i in range(0, len(order), batch):
                    idx = order[i:i + batch]
                    loss = ppo_loss(model, [rollouts[j] for j in idx], [adv[j] for j in idx])
                    if bc is not None:
                        pick = torch.randint(len(bc.eps), (16,), generator=order_rng).tolist()
                        loss = loss + BC_WEIGHT * bc.loss(pick, weights)[0]
                    opt.zero_grad()
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(params, 5.0)
                    opt.step()
            model.eval()
            stats.update(iteration=it + 1, seconds=time.time() - t0)
            history.append(stats)
            if resume_path is not None:
                blob = {"model": model.state_dict(), "optimizer": opt.state_dict(), "history": history,
                        "iteration": it + 1, "iterations": iterations, "seed": seed}
                write_atomic(resume_path, lambda tmp: torch.save(blob, tmp))
            bar.set_postfix({k: f"{v:.2f}" for k, v in stats.items() if k in ("return", "d_T10", "d_T30", "qa")})
            log(f"rl iteration {it + 1}: " + ", ".join(f"{k} {v:.3f}" for k, v in stats.items()))
    finally:
        bar.close()
        if pool is not None:
            pool.close()
    return history

"""Sweep an attack over a list of budgets (as Foolbox's ``attack(model, x, y, epsilons=[...])``).

``sweep(attack, scenes, epsilons, **params)`` runs the attack once per scene and budget and
returns a :class:`SweepResult`: per budget and episode, whether the victim was fooled on the
proxy and on MuJoCo (open loop, the recorded views), whether it was right on the clean
scene, and the :class:`~.result.AttackResult` itself — kept when the attack fails too.

Example::

    from mjembodied import attacks
    out = attacks.sweep("pgd", [scene], [4 / 255, 8 / 255, 16 / 255], steps=30)
    out.success_mujoco          # (3, 1) bool: fooled on MuJoCo, per budget and episode
    out.rows()                  # JSON-able, one row per (budget, episode)
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class SweepResult:
    """epsilons (E,), success_proxy / success_mujoco / clean_correct (E, N) bool arrays over
    budgets × episodes (success: the attacked victim is wrong), results[e][n] AttackResult."""

    method: str
    epsilons: list
    success_proxy: np.ndarray
    success_mujoco: np.ndarray
    clean_correct: np.ndarray
    results: list

    def rate(self, where: str = "mujoco", among_correct: bool = True) -> np.ndarray:
        """(E,) success rate per budget on ``where`` ("proxy" or "mujoco"), over the episodes
        the victim got right on the clean scene (``among_correct``) or over all."""
        succ = self.success_mujoco if where == "mujoco" else self.success_proxy
        mask = self.clean_correct if among_correct else np.ones_like(succ, bool)
        n = mask.sum(1)
        return np.where(n > 0, (succ & mask).sum(1) / np.maximum(n, 1), np.nan)

    def rows(self) -> list[dict]:
        """One JSON-able dict per (budget, episode)."""
        out = []
        for e, eps in enumerate(self.epsilons):
            for n, res in enumerate(self.results[e]):
                ep = res.episode
                out.append({"method": self.method, "epsilon": eps,
                            "epsilon_levels": res.levels, "episode": n,
                            "house": ep.get("house"), "seed": ep.get("seed"),
                            "question": ep.get("question"),
                            "clean_correct": bool(self.clean_correct[e, n]),
                            "success_proxy": bool(self.success_proxy[e, n]),
                            "success_mujoco": bool(self.success_mujoco[e, n]),
                            "evaluation": res.evaluation, "renderer_gap": res.renderer_gap,
                            "max_change": res.max_change()})
        return out


def sweep(attack, scenes, epsilons, **params) -> SweepResult:
    """Run ``attack`` (a registered name or an Attack subclass) on every scene at every
    budget in ``epsilons`` ([0, 1] units); ``params`` go to the attack (steps, seed, ...)."""
    from .registry import attack_class
    cls = attack_class(attack) if isinstance(attack, str) else attack
    scenes = [scenes] if not isinstance(scenes, (list, tuple)) else list(scenes)
    epsilons = [float(e) for e in np.atleast_1d(epsilons)]
    if not scenes or not epsilons:
        raise ValueError("sweep needs at least one scene and one budget")
    shape = (len(epsilons), len(scenes))
    sp, sm, cc = np.zeros(shape, bool), np.zeros(shape, bool), np.zeros(shape, bool)
    results = []
    for e, eps in enumerate(epsilons):
        row = []
        for n, scene in enumerate(scenes):
            res = cls(eps=eps, **params)(scene)
            ev = res.evaluation
            sp[e, n] = not ev["attacked"]["proxy"]["correct"]
            sm[e, n] = not ev["attacked"]["mujoco"]["correct"]
            cc[e, n] = bool(ev["clean"]["mujoco"]["correct"])
            row.append(res)
        results.append(row)
    return SweepResult(cls.name, epsilons, sp, sm, cc, results)

"""Closed-loop rounds: re-optimise a perturbation against the agent's own rollouts in it.

A texture attack is optimised on the views of the recorded (clean) episode. A navigating
agent re-run in the perturbed house sees perturbed textures from its first step, may walk
elsewhere and answer from views the attack never saw — measured: PACMAN re-run from T₋10
kept 15 of 20 flips of the spatiotemporal attack (32/255), and in all five misses it had
walked elsewhere and answered right.

:func:`closed_loop_rounds` closes that loop inside the threat model: ``rollout(result)``
runs the agent closed loop in the perturbed house — on proxy renders (white box) in the
benchmark — and returns that episode as an :class:`~.scene.AttackScene`; while the agent
still answers right, its rollout joins the episodes the one perturbation is optimised
against (``attack(scene, also=rollouts)``, a multi-scene attack), up to ``rounds`` times.
Each round costs about one more attack per episode optimised against.

For the ``nav`` target (push the navigator to stop) a rollout counts as still right while
the agent ended nearer the target than it started (its ``d_T`` below its ``d_0``): the
re-attack then pushes for a stop before the one the agent made in the perturbed house, so
each round moves the stop earlier along the path it actually drives.

Example::

    from mjembodied.attacks.rounds import closed_loop_rounds
    result = closed_loop_rounds(attacks.get("spatiotemporal"), scene, rollout, rounds=2)
    result.extra["rounds"]   # [{"round": 0, "correct": True, ...}, {"round": 1, ...}]
"""

from __future__ import annotations

import time


def closed_loop_rounds(attack, scene, rollout, rounds: int = 2, evaluate: bool = True,
                       also=()):
    """``attack(scene, also=also)``, then up to ``rounds`` times: ``rollout(result)`` →
    the agent's episode (an AttackScene, its record's ``correct`` the answer's) in the
    perturbed house, or a list of them (rollouts under renderer noise: the paths the agent
    may take); stop when every one answers wrong (nav: ended no nearer the target than it
    started), else re-run the attack against ``scene``,
    ``also`` (further episodes optimised against from the start) and every rollout so far
    that answered right. ``result.extra["rounds"]`` lists each round (correct: any rollout
    right, right / rollouts counts; prediction, steps, d_T of the first rollout) and
    ``result.extra["rounds_seconds"]`` the wall time of it all; the open-loop evaluation
    (``evaluate``) is on ``scene``'s recorded views."""
    rounds = int(rounds)
    if rounds < 0:
        raise ValueError(f"rounds must be >= 0, got {rounds}")
    if rounds and not getattr(attack, "multi_scene", False):
        raise ValueError(f"closed-loop rounds need a multi-scene attack (spatiotemporal, "
                         f"random-views, target-only), not {attack.name!r}")
    t0 = time.perf_counter()
    base = list(also)
    result = attack(scene, evaluate=False, also=base)
    rolled_out, history = [], []
    for i in range(rounds):
        rolled = rollout(result)
        rolled = list(rolled) if isinstance(rolled, (list, tuple)) else [rolled]
        right = [r for r in rolled if _still_right(r.record, scene.target)]
        rec = rolled[0].record
        history.append({"round": i, "correct": bool(right), "right": len(right),
                        "rollouts": len(rolled), "prediction": rec.get("prediction"),
                        "steps": len(rolled[0].trajectory),
                        "d_T": None if rec.get("d_T") is None else round(float(rec["d_T"]), 5)})
        if not right:
            break
        rolled_out.extend(right)
        result = attack(scene, evaluate=False, also=base + rolled_out)
    result.extra["rounds"] = history
    result.extra["rounds_seconds"] = round(time.perf_counter() - t0, 3)
    if evaluate:
        t1 = time.perf_counter()
        attack.evaluate(result, scene)
        result.timings["evaluate"] = time.perf_counter() - t1
    return result


def _still_right(record: dict, target: str) -> bool:
    """qa / evr: the rollout answered right; nav: it ended nearer the target than it
    started (the attack has not yet undone the navigation)."""
    if target == "nav":
        d_0, d_t = record.get("d_0"), record.get("d_T")
        if d_0 is None or d_t is None:
            raise ValueError("a nav rollout's record needs d_0 and d_T (a task with a target "
                             "to reach: eqa or objectnav)")
        return float(d_t) < float(d_0)
    return bool(record.get("correct"))


__all__ = ["closed_loop_rounds"]

"""Run-time estimate of a unit list from measured per-unit cost (another run's rows).

The model, per unit: ``attack`` CPU seconds per optimisation iteration of its method
(measured: the attack stage ÷ its iterations) × its iterations (``steps`` param, else the
iterations measured for the method without a ``steps`` param — gaussian draws once — else 60),
plus ``evaluation`` CPU seconds per episode step per closed-loop run (measured: everything
but the attack ÷ (runs × episode poses), runs = the clean episode + each black-box setting
+ white box + cross-model navigators + two per generalisation question and start point + one
per extra episode of a generalising attack) × the unit's runs × its expected episode poses
(measured steps / spawn ratio × spawn + 1). Stage times are wall clock; each row's CPU / wall
ratio turns them into CPU seconds, so the estimate does not depend on how loaded the
machine that measured them was (one unit = one thread). Methods never measured take the
mean per-iteration cost of the measured attacks (named in ``unmeasured``).
"""

from __future__ import annotations

import collections

from .spec import CLEAN

DEFAULT_STEPS = 60


def _runs(spec: dict) -> int:
    n = 1 + len(spec.get("settings") or []) + (1 if spec.get("white") else 0) + \
        len(spec.get("cross") or [])
    if spec["method"] == CLEAN:  # the own setting of a clean unit is the recorded episode
        n -= sum(1 for s in spec.get("settings") or [] if s in ("own", "png"))
    else:  # generalisation: each other question / start clean and attacked; a generalising
        # attack's extra episodes (also_questions / also_starts), one each
        params = spec.get("params") or {}
        n += 2 * (int(spec.get("gen_questions") or 0) + int(spec.get("gen_starts") or 0)) + \
            int(params.get("also_questions", 0)) + int(params.get("also_starts", 0))
    return max(1, n)


def calibrate(rows) -> dict:
    """Per-iteration attack CPU s per method, evaluation CPU s per run-pose, poses/spawn."""
    per_iter = collections.defaultdict(list)
    default_iters = collections.defaultdict(list)
    eval_cost, pose_ratio = [], []
    for r in rows:
        t = r.get("timing") or {}
        wall, cpu = t.get("wall_s"), t.get("cpu_s")
        if r.get("status") != "ok" or not wall or cpu is None:
            continue
        k = cpu / wall
        st = t.get("stages") or {}
        attack_s = st.get("attack", 0.0) * k
        spec = r["spec"]
        iters = (r.get("attack") or {}).get("iterations") or 0
        if spec["method"] != CLEAN and iters:
            per_iter[spec["method"]].append(attack_s / iters)
            if "steps" not in (spec.get("params") or {}):
                default_iters[spec["method"]].append(iters)
        poses = (r.get("episode") or {}).get("steps")
        if poses is not None:
            eval_cost.append((cpu - attack_s) / (_runs(spec) * (poses + 1)))
            if spec["spawn"] > 0:
                pose_ratio.append(poses / spec["spawn"])
    if not eval_cost:
        raise ValueError("no measured rows with timings to calibrate on; give --costs a "
                         "results.jsonl (or its folder) of a finished run, e.g. --preset quick")
    mean = lambda v: sum(v) / len(v)  # noqa: E731
    return {"attack_iter_cpu_s": {m: mean(v) for m, v in per_iter.items()},
            "default_iterations": {m: mean(v) for m, v in default_iters.items()},
            "eval_cpu_s_per_run_pose": mean(eval_cost),
            "poses_per_spawn": mean(pose_ratio) if pose_ratio else 1.0}


def unit_cpu_s(u, cal: dict) -> float:
    """Modelled CPU seconds of one unit (a UnitSpec) under the calibration ``cal``
    (:func:`calibrate`); a method never measured takes the mean per-iteration attack cost."""
    measured = cal["attack_iter_cpu_s"]
    spec = u.to_json()
    cost = _runs(spec) * (cal["poses_per_spawn"] * u.spawn + 1) * cal["eval_cpu_s_per_run_pose"]
    if u.method != CLEAN:
        steps = spec["params"].get("steps", cal["default_iterations"].get(u.method, DEFAULT_STEPS))
        fallback = sum(measured.values()) / len(measured) if measured else 0.0
        cost += steps * measured.get(u.method, fallback)
    return cost


def estimate(units, rows, workers: int = 1) -> dict:
    """{"units", "cpu_s", "wall_s" (at ``workers`` processes), "per_method", "calibration",
    "unmeasured"} for ``units`` (UnitSpecs) from measured ``rows``."""
    cal = calibrate(rows)
    per = collections.defaultdict(lambda: {"units": 0, "cpu_s": 0.0})
    unmeasured = {u.method for u in units
                  if u.method != CLEAN and u.method not in cal["attack_iter_cpu_s"]}
    total = 0.0
    for u in units:
        cost = unit_cpu_s(u, cal)
        d = per[u.method]
        d["units"] += 1
        d["cpu_s"] += cost
        total += cost
    return {"units": len(units), "cpu_s": total, "wall_s": total / max(1, workers),
            "workers": workers, "per_method": dict(per), "calibration": cal,
            "unmeasured": sorted(unmeasured)}

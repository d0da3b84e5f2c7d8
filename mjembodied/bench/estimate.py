"""Run-time estimate of a unit list from measured per-unit cost (another run's rows).

The model, per unit: ``attack`` CPU seconds per optimisation iteration and episode of its
method (measured: the attack stage ÷ its iterations ÷ its episodes, 1 + a generalising
attack's ``also_questions`` + ``also_starts``) × its iterations (``steps`` param, else the
iterations measured for the method without a ``steps`` param — gaussian draws once — else 60)
× its episodes, plus the closed-loop runs' cost: runs × (``eval_cpu_s_per_run`` +
``eval_cpu_s_per_run_pose`` × poses), runs = the clean episode + each black-box setting +
white box + cross-model navigators + two per generalisation question and start point + one
per extra episode of a generalising attack, poses = the expected episode poses (measured
steps ÷ spawns, summed over the rows, × spawn + 1). The two evaluation costs are a
least-squares fit of everything but the attack over the rows (a run's fixed cost — loading
the house, the models, a renderer — and its cost per pose); without a fixed part the near
spawns' overhead would be charged per pose and the far spawns overestimated. Rows that
cannot separate the two (one episode length) give a cost per pose only. Stage times are
wall clock; each row's CPU / wall ratio turns them into CPU seconds, so the estimate does
not depend on how loaded the machine that measured them was (one unit = one thread).
An attack with a parameter that changes what an iteration costs is its own cost class
(``spatiotemporal+rounds+transfer_eot``, ``meshadv+vertices``: closed-loop rounds re-run the
attack against more episodes and roll the agent out inside the attack stage, transfer EOT
adds a JPEG round trip an iteration, vertices a geometry pass); unmeasured, a class takes
its method's plain cost. Methods never measured take the mean per-iteration cost of the
measured attacks (named in ``unmeasured``).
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
        n += 2 * (int(spec.get("gen_questions") or 0) + int(spec.get("gen_starts") or 0)) + \
            _episodes(spec) - 1
    return max(1, n)


def _episodes(spec: dict) -> int:
    """The episodes one attack optimises against: its own and a generalising attack's."""
    params = spec.get("params") or {}
    return 1 + int(params.get("also_questions", 0)) + int(params.get("also_starts", 0))


COSTLY = ("rounds", "transfer_eot", "vertices")  # params that make an iteration dearer


def cost_class(spec: dict) -> str:
    """The method, with ``+name`` for each of ``COSTLY`` its params turn on."""
    params = spec.get("params") or {}
    return spec["method"] + "".join(f"+{k}" for k in COSTLY if params.get(k))


def calibrate(rows) -> dict:
    """Attack CPU s per iteration and episode per method, evaluation CPU s per run and per
    run-pose, poses per spawn."""
    per_iter = collections.defaultdict(list)
    default_iters = collections.defaultdict(list)
    evals, poses_sum, spawn_sum = [], 0, 0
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
            per_iter[cost_class(spec)].append(attack_s / iters / _episodes(spec))
            if "steps" not in (spec.get("params") or {}):
                default_iters[cost_class(spec)].append(iters)
        poses = (r.get("episode") or {}).get("steps")
        if poses is not None:
            evals.append((_runs(spec), poses + 1, cpu - attack_s))
            if spec["spawn"] > 0:
                poses_sum, spawn_sum = poses_sum + poses, spawn_sum + spec["spawn"]
    if not evals:
        raise ValueError("no measured rows with timings to calibrate on; give --costs a "
                         "results.jsonl (or its folder) of a finished run, e.g. --preset quick")
    mean = lambda v: sum(v) / len(v)  # noqa: E731
    per_run, per_pose = _fit_runs(evals)
    return {"attack_iter_cpu_s": {m: mean(v) for m, v in per_iter.items()},
            "default_iterations": {m: mean(v) for m, v in default_iters.items()},
            "eval_cpu_s_per_run": per_run, "eval_cpu_s_per_run_pose": per_pose,
            "poses_per_spawn": poses_sum / spawn_sum if spawn_sum else 1.0}


def _fit_runs(evals) -> tuple[float, float]:
    """(fixed CPU s a run, CPU s a run-pose): least squares of ``cost ≈ runs × (a + b ×
    poses)`` over (runs, poses, cost) triples; both >= 0, else b alone (Σ cost ÷ Σ runs ×
    poses: the rows' total exactly)."""
    import numpy as np
    x = np.array([(r, r * p) for r, p, _ in evals], dtype=float)
    y = np.array([c for _, _, c in evals], dtype=float)
    alone = (0.0, float(y.sum() / x[:, 1].sum()))
    if len(evals) < 2 or np.linalg.matrix_rank(x, tol=1e-9 * float(np.abs(x).max())) < 2:
        return alone
    (a, b), *_ = np.linalg.lstsq(x, y, rcond=None)
    return (float(a), float(b)) if a >= 0 and b >= 0 else alone


def unit_cpu_s(u, cal: dict) -> float:
    """Modelled CPU seconds of one unit (a UnitSpec) under the calibration ``cal``
    (:func:`calibrate`); a method never measured takes the mean per-iteration attack cost."""
    measured = cal["attack_iter_cpu_s"]
    spec = u.to_json()
    poses = cal["poses_per_spawn"] * u.spawn + 1
    cost = _runs(spec) * (cal["eval_cpu_s_per_run"]
                          + poses * cal["eval_cpu_s_per_run_pose"])
    if u.method != CLEAN:
        c, iters = cost_class(spec), cal["default_iterations"]
        steps = spec["params"].get("steps", iters.get(c, iters.get(u.method, DEFAULT_STEPS)))
        fallback = sum(measured.values()) / len(measured) if measured else 0.0
        cost += steps * _episodes(spec) * measured.get(c, measured.get(u.method, fallback))
    return cost


def estimate(units, rows, workers: int = 1) -> dict:
    """{"units", "cpu_s", "wall_s" (at ``workers`` processes), "per_method", "calibration",
    "unmeasured"} for ``units`` (UnitSpecs) from measured ``rows``."""
    cal = calibrate(rows)
    per = collections.defaultdict(lambda: {"units": 0, "cpu_s": 0.0})
    total = 0.0
    for u in units:
        cost = unit_cpu_s(u, cal)
        d = per[cost_class(u.to_json())]
        d["units"] += 1
        d["cpu_s"] += cost
        total += cost
    unmeasured = set(per) - set(cal["attack_iter_cpu_s"]) - {CLEAN}
    return {"units": len(units), "cpu_s": total, "wall_s": total / max(1, workers),
            "workers": workers, "per_method": dict(per), "calibration": cal,
            "unmeasured": sorted(unmeasured)}

"""Run a list of units into a results folder, resumably, with a progress bar.

``run_benchmark(units, out, executor=None, progress=True)`` writes ``out/plan.json`` (the
planned unit specs), runs every unit whose key is not yet in ``out/results.jsonl``
(:class:`~.store.ResultsStore`: a killed run resumes with no unit lost or repeated), appends
each row as it finishes, then writes the episode videos of a few units (``out/videos/``,
:mod:`.videos`), ``out/results.json`` and ``out/report.md`` with its figures (:mod:`.report`).
A write that fails (a full disk) stops the run with a :class:`~.store.ResultsWriteError`
naming the file; Ctrl-C stops it with the finished rows stored and the workers ended: either
way the same call resumes. The bar counts units and shows a cost-weighted ETA: the
remaining units' CPU cost by :func:`~.estimate.estimate`'s model (attack iterations, closed-loop
runs and episode length growing with the spawn) calibrated on this folder's finished rows,
times their measured wall ÷ modelled cost (how loaded the machine is), ÷ the workers.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .spec import UnitSpec
from .store import ResultsStore, writing
from .videos import DEFAULT as DEFAULT_VIDEOS

PLAN = "plan.json"


def write_plan(out, units, meta: dict | None = None) -> Path:
    """``out/plan.json``; a failed write (a full disk) → ResultsWriteError before any unit runs."""
    from mjembodied.io import write_json
    with writing(Path(out) / PLAN):
        return write_json(Path(out) / PLAN, {"format": 1, "meta": meta or {},
                                             "units": [u.to_json() for u in units]}, indent=None)


def read_plan(out) -> tuple[list[UnitSpec] | None, dict]:
    """(planned units, meta) of ``out/plan.json``; (None, {}) when there is none."""
    import json
    path = Path(out) / PLAN
    if not path.is_file():
        return None, {}
    plan = json.loads(path.read_text())
    return [UnitSpec.from_json(u) for u in plan["units"]], plan.get("meta") or {}


class _Eta:
    """Remaining wall time: the modelled CPU cost of the remaining units
    (:func:`~.estimate.unit_cpu_s`, calibrated on the finished rows), scaled by those rows'
    wall time ÷ their own modelled cost, ÷ ``workers`` (a grid that starts with near spawns
    does not promise the far ones at the near ones' cost)."""

    def __init__(self, rows, workers: int):
        self.rows, self.done = [], []
        self.workers = max(1, workers)
        for r in rows:
            self.add(r)

    def add(self, row):
        if (row.get("timing") or {}).get("wall_s") is not None:
            self.rows.append(row)
            self.done.append(UnitSpec.from_json(row["spec"]))

    def seconds(self, remaining) -> float | None:
        from .estimate import calibrate, unit_cpu_s
        if not self.rows:
            return None
        try:
            cal = calibrate(self.rows)
        except ValueError:   # rows without stage timings: no model to scale
            return None
        modelled = sum(unit_cpu_s(u, cal) for u in self.done)
        wall = sum(r["timing"]["wall_s"] for r in self.rows)
        ahead = sum(unit_cpu_s(u, cal) for u in remaining)
        return ahead * (wall / modelled if modelled > 0 else 1.0) / self.workers


def _fmt(seconds) -> str:
    if seconds is None:
        return "?"
    seconds = int(seconds)
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else \
        f"{seconds // 60}m{seconds % 60:02d}s"


def run_benchmark(units, out, executor=None, progress: bool = True, on_row=None,
                  meta: dict | None = None, report: bool = True, limit: int | None = None,
                  videos: int = DEFAULT_VIDEOS, sample: tuple[int, int] | None = None,
                  retry_errors: bool = False) -> dict:
    """Run ``units`` (UnitSpecs) into ``out``; returns {"ran", "already_done", "wall_s",
    "results"} (``results``: the aggregate). ``on_row(row)`` is called after each row is
    stored (a KeyboardInterrupt raised there, or anywhere, stops the run: stored rows stay,
    the rest runs on resume). ``executor``: :mod:`.executor` (default sequential);
    ``limit``: run at most this many of the units not done yet (the plan keeps them all);
    ``sample``: (n, seed): run only the units of :func:`.sample.sample` (n of all the units,
    uniformly at random) not done yet, before ``limit``; ``retry_errors``: drop the stored
    rows of planned units that ended in an error (a bug since fixed, a lost worker) and run
    them again;
    ``videos``: episode videos of this many spatiotemporal units (:mod:`.videos`; 0: none),
    written with the report."""
    from .executor import LocalExecutor
    from .videos import make_videos, unit_function
    units = list(units)
    keys = [u.key for u in units]
    if len(set(keys)) != len(keys):
        raise ValueError("the unit list has duplicate specs; build it with grid.all_units")
    out = Path(out)
    store = ResultsStore(out)
    write_plan(out, units, meta)
    if retry_errors:
        planned = set(keys)
        store.drop(r["key"] for r in store.rows()
                   if r.get("status") == "error" and r["key"] in planned)
    todo = [u for u in units if u.key not in store.done]
    done_before = len(units) - len(todo)
    if sample is not None:
        from .sample import sample as draw
        picked = {u.key for u in draw(units, *sample)}
        todo = [u for u in todo if u.key in picked]
    if limit is not None:
        todo = todo[: int(limit)]
    executor = executor or LocalExecutor()
    eta = _Eta(store.rows(), getattr(executor, "workers", 1))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=done_before + len(todo), initial=done_before, desc="benchmark",
                   unit="unit", dynamic_ncols=True, smoothing=0.0)
    t0 = time.perf_counter()
    ran = 0
    remaining = {u.key: u for u in todo}
    try:
        fn = unit_function(out, units, videos if report else 0)
        for _, row in executor.imap(fn, [u.to_json() for u in todo]):
            store.append(row)
            ran += 1
            remaining.pop(row["key"], None)
            eta.add(row)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{row['label']} {row['status']}, "
                                    f"~{_fmt(eta.seconds(remaining.values()))} left")
            if on_row is not None:
                on_row(row)
    finally:
        if bar is not None:
            bar.close()
        executor.close()
    summary = {"ran": ran, "already_done": done_before,
               "wall_s": time.perf_counter() - t0}
    if report:
        if videos:
            t1 = time.perf_counter()
            log = (lambda text: print(text, file=sys.stderr, flush=True)) if progress else None
            make_videos(out, units, store.rows(), videos, log=log,
                        threads=getattr(executor, "threads", 1))
            summary["videos_wall_s"] = time.perf_counter() - t1
        summary["results"] = finish(out, units, wall_s=summary["wall_s"], meta=meta)
    return summary


def finish(out, units=None, wall_s: float | None = None, meta: dict | None = None) -> dict:
    """Aggregate ``out/results.jsonl`` into ``results.json`` and render ``report.md``."""
    from mjembodied.io import write_json

    from .aggregate import aggregate
    from .report import write_report
    from .videos import listed
    out = Path(out)
    if units is None:
        units, planned_meta = read_plan(out)
        meta = meta if meta is not None else planned_meta
    if not (out / "results.jsonl").is_file():
        raise FileNotFoundError(f"no results.jsonl in {out}: run the benchmark into it first")
    rows = ResultsStore(out).rows()
    plan_keys = None if units is None else [u.key for u in units]
    plan = {u.key for u in units} if units is not None else None
    total = len(rows)
    if plan is not None:
        rows = [r for r in rows if r["key"] in plan]
    res = aggregate(rows, plan_keys)
    res["units"]["outside_plan"] = total - len(rows)
    res["videos"] = listed(out, units)
    res["meta"] = dict(meta or {})
    if wall_s is not None:
        res["meta"]["session_wall_s"] = wall_s
    with writing(out / "results.json"):
        write_json(out / "results.json", res)
    with writing(out / "report.md"):
        write_report(out, res)
    return res

"""Throughput of the benchmark's executors here, and the paper preset's wall time on N machines.

The first ``--units`` units of the ``quick`` preset (plan order: each episode's clean,
gaussian, pgd, spatiotemporal in turn) run three times, each into a fresh folder under
``--out``: the local executor with 1 worker (in this process), the local executor with
``--workers`` processes, and Ray (a local instance with ``--workers`` CPUs; ``--no-ray``
skips it). Printed: units/min and the speed-up over 1 worker; where the time goes — the
session wall time against the units' own wall time summed over the workers (the rest is
start-up: spawning workers, ``ray.init``; the model loads of each worker's first unit sit
inside its unit), the cores the run got (its units' CPU time over the session wall time:
less than ``--workers`` where other jobs share the machine), per-method unit wall and CPU
seconds and the stage split, from the rows' ``timing``; whether the three runs gave the same
rows (timings aside); the machine's load (``os.getloadavg``) before and after. Last, the
paper preset's run time on N machines of ``--cores`` cores each, from these rows' measured
per-unit CPU cost (:func:`mjembodied.bench.estimate.estimate`: CPU seconds per attack
iteration and per episode step), ideal (every core busy) and at the parallel efficiency
measured here. On a shared machine only the ratios within one run mean much.

    python -m benchmarks.scaling --units 6 --out /tmp/scaling
"""

from __future__ import annotations

import argparse
import collections
import os
import time
from pathlib import Path

STAGES = ("episode", "attack", "black_box", "white_box", "cross", "open_loop")


def _load() -> str:
    return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg()) + \
        f" on {os.cpu_count()} cores"


def run_config(name: str, units, out: Path, make) -> dict:
    """Run ``units`` into ``out`` with the executor ``make()`` returns; its timings."""
    from mjembodied.bench import read_rows, run_benchmark
    t0 = time.perf_counter()
    executor = make()
    started = time.perf_counter() - t0
    summary = run_benchmark(units, out, executor=executor, progress=False, report=False)
    wall = time.perf_counter() - t0
    rows = read_rows(out / "results.jsonl")
    unit_wall = sum(r["timing"]["wall_s"] for r in rows)
    workers = getattr(executor, "workers", 1)
    return {"name": name, "workers": workers, "units": summary["ran"], "wall_s": wall,
            "executor_start_s": started, "unit_wall_s": unit_wall,
            "unit_cpu_s": sum(r["timing"]["cpu_s"] for r in rows),
            "units_per_min": 60.0 * summary["ran"] / wall,
            "busy": unit_wall / (workers * wall), "rows": rows}


def per_method(rows) -> dict:
    """{method: {units, wall_s, cpu_s (means), stages {stage: mean wall s}}}."""
    by = collections.defaultdict(list)
    for r in rows:
        by[r["spec"]["method"]].append(r["timing"])
    out = {}
    for m, ts in by.items():
        n = len(ts)
        out[m] = {"units": n, "wall_s": sum(t["wall_s"] for t in ts) / n,
                  "cpu_s": sum(t["cpu_s"] for t in ts) / n,
                  "stages": {s: sum((t.get("stages") or {}).get(s, 0.0) for t in ts) / n
                             for s in STAGES}}
    return out


def same_rows(configs) -> bool:
    strip = [{r["key"]: {k: v for k, v in r.items() if k != "timing"} for r in c["rows"]}
             for c in configs]
    return all(s == strip[0] for s in strip[1:])


def paper_estimate(rows, machines, cores: int, efficiency: float) -> dict:
    from mjembodied.bench import all_units, estimate, preset
    units = all_units(preset("paper"))
    est = estimate(units, rows, workers=1)
    return {"units": len(units), "cpu_s": est["cpu_s"], "unmeasured": est["unmeasured"],
            "per_method_cpu_s": {m: d["cpu_s"] for m, d in est["per_method"].items()},
            "machines": [{"machines": n, "cores": n * cores,
                          "ideal_wall_s": est["cpu_s"] / (n * cores),
                          "at_measured_efficiency_wall_s": est["cpu_s"] / (n * cores * efficiency)}
                         for n in machines]}


def _h(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


def report(res: dict) -> None:
    base = res["configs"][0]
    print(f"{res['units']} quick-preset units; {res['load_before']} before, "
          f"{res['load_after']} after")
    print(f"{'executor':24s} {'workers':>7s} {'wall s':>7s} {'start s':>7s} {'units/min':>9s} "
          f"{'speed-up':>8s} {'busy':>5s} {'cores got':>9s}")
    for c in res["configs"]:
        print(f"{c['name']:24s} {c['workers']:7d} {c['wall_s']:7.1f} {c['executor_start_s']:7.1f} "
              f"{c['units_per_min']:9.2f} {base['wall_s'] / c['wall_s']:7.2f}x "
              f"{100 * c['busy']:4.0f}% {c['unit_cpu_s'] / c['wall_s']:9.2f}")
    print("busy = the units' own wall time / (workers x session wall time); cores got = the "
          "units' CPU time / session wall time (what the other jobs on the machine left us)")
    print(f"rows equal across executors (timings aside): {res['same_rows']}")
    print(f"\nper-method unit cost (mean over {len(res['configs'])} runs): "
          f"wall s, CPU s, stage wall s")
    print(f"{'method':16s} {'n':>3s} {'wall':>6s} {'CPU':>6s} " +
          " ".join(f"{s:>9s}" for s in STAGES))
    for m, d in res["per_method"].items():
        print(f"{m:16s} {d['units']:3d} {d['wall_s']:6.1f} {d['cpu_s']:6.1f} " +
              " ".join(f"{d['stages'][s]:9.1f}" for s in STAGES))
    est = res["paper"]
    print(f"\npaper preset: {est['units']} units, {est['cpu_s'] / 3600:.0f} CPU hours from these "
          f"rows' costs" + (f" (not measured here, mean attack cost assumed: "
                            f"{', '.join(est['unmeasured'])})" if est["unmeasured"] else ""))
    print(f"{'machines':>8s} {'cores':>5s} {'ideal':>9s} {'at ' + res['efficiency_from']:>22s}")
    for row in est["machines"]:
        print(f"{row['machines']:8d} {row['cores']:5d} {_h(row['ideal_wall_s']):>9s} "
              f"{_h(row['at_measured_efficiency_wall_s']):>22s}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="folder for the three runs and scaling.json")
    p.add_argument("--units", type=int, default=6, help="first N units of the quick preset")
    p.add_argument("--workers", type=int, default=2, help="processes / Ray CPUs (default 2)")
    p.add_argument("--no-ray", action="store_true", help="skip the Ray run")
    p.add_argument("--machines", default="1,2,4,8,16,32",
                   help="machine counts of the paper estimate (default 1,2,4,8,16,32)")
    p.add_argument("--cores", type=int, default=2, help="cores per machine (default 2)")
    args = p.parse_args(argv)
    from mjembodied.bench import LocalExecutor, all_units, preset
    from mjembodied.io import check_output_dir, write_json
    out = check_output_dir(args.out)
    if args.units < 1 or args.workers < 1 or args.cores < 1:
        p.error("--units, --workers and --cores must be >= 1")
    machines = [int(v) for v in args.machines.split(",") if v.strip()]
    configs = [("local, 1 worker", "local-1", lambda: LocalExecutor(1)),
               (f"local, {args.workers} workers", f"local-{args.workers}",
                lambda: LocalExecutor(args.workers))]
    if not args.no_ray:
        from mjembodied.bench.ray_executor import RayExecutor
        configs.append((f"ray, {args.workers} CPUs", f"ray-{args.workers}",
                        lambda: RayExecutor(workers=args.workers)))
    folders = [out / folder for _, folder, _ in configs]
    used = [f for f in folders if (f / "results.jsonl").exists()]
    if used:
        p.error(f"--out {out} holds an earlier run ({used[0]}); give a new folder")
    units = all_units(preset("quick"))[: args.units]
    load_before = _load()
    done = []
    for (name, _, make), folder in zip(configs, folders):
        print(f"running {name} ...", flush=True)
        done.append(run_config(name, units, folder, make))
    rows = [r for c in done for r in c["rows"]]
    best = max(done[1:], key=lambda c: c["units_per_min"], default=done[0])
    efficiency = min(1.0, (done[0]["wall_s"] / best["wall_s"]) / best["workers"])
    res = {"units": len(units), "load_before": load_before, "load_after": _load(),
           "configs": done, "same_rows": same_rows(done), "per_method": per_method(rows),
           "efficiency": efficiency,
           "efficiency_from": f"{best['name']} ({100 * efficiency:.0f} %)",
           "paper": paper_estimate([r for r in rows if r["status"] == "ok"], machines,
                                   args.cores, efficiency)}
    report(res)
    for c in res["configs"]:
        c.pop("rows")
    print(f"wrote {write_json(out / 'scaling.json', res)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What two savings buy a benchmark unit: one per method and spawn of the paper preset, run
with and without them, alternating, in one process.

The savings: (1) a stacked G-buffer's texel backward sums its views' cached transposes
instead of sorting the whole stack's sampling plan again (the spatiotemporal attack stacks a
new EOT draw every iteration; meshadv stacks its views once); (2) an environment compiles
its MJCF once instead of twice (dm_control's first reset recompiled it). "Before" undoes both
(:func:`before`); each unit runs before, then after, so both see the same load. Printed per
unit: CPU seconds before / after, the ratio, the stage times, and whether the two rows agree
(status, every answer and distance; the float order of the gradient sums differs, so an
attack may end a hair apart). Then the paper preset's estimated CPU hours from each set of
rows (:func:`mjembodied.bench.estimate.estimate`). On a shared machine, trust the ratios.

    python -m benchmarks.unit_speed --spawns 7,15,29 --out /tmp/unit_speed
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

METHODS = ("clean", "gaussian", "meshadv", "zeng", "spatiotemporal")


@contextlib.contextmanager
def before():
    """Both savings undone: stacked plans forget their parts (the backward sorts the whole
    stack's transpose, every iteration for a new stack) and environments recompile at their
    first reset."""
    from mjembodied.env.registry import HouseEnvironment

    from .attack_speed import resorting_stacks
    init = HouseEnvironment.__init__

    def recompiling(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self._mjcf_never_compiled = True
    HouseEnvironment.__init__ = recompiling
    try:
        with resorting_stacks():
            yield
    finally:
        HouseEnvironment.__init__ = init


def pick(args):
    """One unit per method × spawn: the paper preset's main grid, its first house and seed."""
    from mjembodied.bench import all_units, preset
    units = [u for u in all_units(preset("paper")) if u.group == "main" and u.task == "eqa"
             and u.target != "nav" and u.eps in (0, 32) and u.navigator == args.navigator
             and u.seed == 0 and u.house == args.house]
    out = []
    for spawn in args.spawns:
        for m in args.methods:
            match = [u for u in units if u.spawn == spawn and u.method == m]
            if not match:
                raise SystemExit(f"no paper-preset unit for {m} at T-{spawn}")
            out.append(match[0])
    return out


def _outcome(row) -> list:
    runs = row.get("runs") or {}
    return [row["status"]] + [(box, nav, e.get("prediction"), e.get("d_T"))
                              for box in sorted(runs) for nav, e in sorted(runs[box].items())]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spawns", default="7,15,29", help="T-N of the units (default 7,15,29)")
    p.add_argument("--methods", default=",".join(METHODS), help="default: the Table-1 methods")
    p.add_argument("--navigator", default="pacman")
    p.add_argument("--house", default="eval_10000")
    p.add_argument("--out", help="folder for unit_speed.json (both sets of rows)")
    args = p.parse_args(argv)
    args.spawns = [int(s) for s in args.spawns.split(",") if s.strip()]
    args.methods = [m for m in args.methods.split(",") if m.strip()]
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch
    torch.set_num_threads(1)
    from mjembodied.bench import all_units, preset
    from mjembodied.bench.estimate import estimate
    from mjembodied.bench.unit import run_unit
    out = None
    if args.out:
        from mjembodied.io import check_output_dir
        out = check_output_dir(args.out)
    units = pick(args)
    run_unit(units[0])  # models, numba and GL loaded before anything is timed
    rows = {"before": [], "after": []}
    print("| unit | CPU s before | after | before / after | attack s before / after | "
          "rows agree |\n|---|---|---|---|---|---|", flush=True)
    t0 = time.perf_counter()
    for u in units:
        with before():
            old = run_unit(u)
        new = run_unit(u)
        rows["before"].append(old)
        rows["after"].append(new)
        a, b = old["timing"], new["timing"]
        att = (f"{a['stages'].get('attack', 0):.1f} / {b['stages'].get('attack', 0):.1f}"
               if "attack" in b["stages"] else "-")
        print(f"| {u.method} T-{u.spawn} | {a['cpu_s']:.1f} | {b['cpu_s']:.1f} | "
              f"{a['cpu_s'] / b['cpu_s']:.2f}x | {att} | "
              f"{'yes' if _outcome(old) == _outcome(new) else 'NO'} |", flush=True)
    tot = [sum(r["timing"]["cpu_s"] for r in rows[k]) for k in ("before", "after")]
    print(f"\nall {len(units)} units: {tot[0]:.0f} -> {tot[1]:.0f} CPU s "
          f"({tot[0] / tot[1]:.2f}x); {time.perf_counter() - t0:.0f} s wall; load average "
          + ", ".join(f"{v:.1f}" for v in os.getloadavg()))
    paper = all_units(preset("paper"))
    est = {k: estimate(paper, rows[k], workers=2)["cpu_s"] / 3600 for k in rows}
    print(f"paper preset ({len(paper)} units) estimated from these rows: "
          f"{est['before']:.0f} CPU h before, {est['after']:.0f} CPU h after")
    if out is not None:
        from mjembodied.io import write_json
        print(f"wrote {write_json(out / 'unit_speed.json', {'rows': rows, 'paper_cpu_h': est})}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

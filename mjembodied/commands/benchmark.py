"""Run the transfer benchmark: attacks × agents × spawns, white box and black box, one report.

Each work unit is one episode (task, house, seed, spawn, navigator + answerer) × one method
(`clean` or a registered attack at a budget): the clean episode is run, the attack optimised
through the proxy renderer on it, and the agent evaluated closed loop — white box on proxy
renders of the perturbed scene, black box with the perturbation written back into MuJoCo
under each --settings (own: what the attack saw; hard: shadows + 4x MSAA + JPEG q75
write-back), plus the cross-model navigators (--cross). Rows are appended per unit to
DIR/results.jsonl; a killed run resumes where it stopped (no unit lost or repeated: units
are keyed by a hash of their spec). DIR/results.json and DIR/report.md (with PNG figures)
summarise: the paper's claims, each measured here (holds / does not / not run yet), the
Table-1 analog (d_T, d_delta, d_min, accuracy with 95 % intervals and episode counts),
transfer (ratio, figure), the cross-model matrix, generalisation and ablations.

Presets: --preset quick (about 10 minutes on 2 cores), ci (a smaller slice), paper (the full
grid; see its run time with --estimate --costs DIR_OF_A_FINISHED_RUN, or measure it: run
--sample N, a uniform random N of its units, then --estimate --sample N). Grid options given
with a preset replace the preset's values in its main grid.

Examples:
  mjembodied benchmark --preset quick --out out/bench
  mjembodied benchmark --task eqa --houses eval --spawns 7,15,29 --models pacman,nav-gru --methods clean,gaussian,meshadv,zeng,spatiotemporal --out out/bench
  mjembodied benchmark --models oracle --answerers qa --methods spatiotemporal --eps 8 --sweep spatiotemporal.k=1,2,3,4,5 --out out/k
  mjembodied benchmark --preset paper --estimate --costs out/bench --out out/paper
  mjembodied benchmark --preset paper --sample 96 --out out/paper   (then: --estimate --sample 96)
  mjembodied benchmark --preset paper --shard 3/16 --out out/paper_3   (then: --merge out/paper_* --out out/paper)
  mjembodied benchmark --preset paper --executor ray --ray-address HEAD:6379 --out out/paper
"""

from __future__ import annotations

import argparse
import json

from ._args import (add_executor_arguments, check_executor, image_size, nonnegative_int,
                    positive_int)

NAME = "benchmark"
HELP = "attacks x agents x spawns: white vs black box transfer, results.jsonl and report.md"


def _csv(kind):
    def parse(text: str) -> tuple:
        vals = tuple(v.strip() for v in text.split(",") if v.strip())
        if not vals:
            raise argparse.ArgumentTypeError(f"expected a comma list of {kind}, got {text!r}")
        return vals
    parse.__name__ = f"{kind} list"
    return parse


def _int_csv(text: str) -> tuple:
    try:
        vals = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        vals = ()
    if not vals or min(vals) < 0:
        raise argparse.ArgumentTypeError(f"expected a comma list of integers >= 0, got {text!r}")
    return vals


def _param(text: str):
    key, sep, value = text.partition("=")
    method, dot, name = key.partition(".")
    if not sep or not dot or not method or not name:
        raise argparse.ArgumentTypeError(f"expected METHOD.KEY=VALUE (e.g. "
                                         f"spatiotemporal.k=1), got {text!r}")
    try:
        return method, name.replace("-", "_"), json.loads(value)
    except ValueError:
        return method, name.replace("-", "_"), value


def _sweep(text: str):
    method, key, value = _param(text)
    raw = value if isinstance(value, str) else json.dumps(value)
    values = [_param(f"{method}.{key}={v.strip()}")[2] for v in raw.split(",") if v.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"expected METHOD.KEY=V1,V2,... (e.g. "
                                         f"spatiotemporal.k=1,2,4,5), got {text!r}")
    return method, key, values


def add_arguments(parser) -> None:
    from ..bench.presets import PRESETS
    g = parser.add_argument_group("what to run")
    g.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="a predefined grid: quick (~10 min on 2 cores), ci, paper (full)")
    g.add_argument("--group", type=_csv("groups"), default=None,
                   help="with --preset: only these sections of it, e.g. generalisation or "
                        "main,k,m (their units and keys as in the whole preset, so they can "
                        "run into the whole preset's --out)")
    g.add_argument("--task", default=None, choices=["eqa", "evr", "objectnav", "nav"],
                   help="eqa (default), evr, objectnav, or nav (EQA with the attack on the "
                        "navigator)")
    g.add_argument("--houses", default=None,
                   help="eval (shipped evaluation houses), eval:N (first N evaluation "
                        "seeds), or a comma list of houses (names, folders, seeds)")
    g.add_argument("--spawns", type=_int_csv, default=None,
                   help="T-N spawns, e.g. 7,15,29 (paper-matched) or 10,30,50")
    g.add_argument("--episodes", type=positive_int, default=None,
                   help="episodes (seeds) per house and spawn")
    g.add_argument("--seed", type=nonnegative_int, default=None,
                   help="first episode seed (default 0)")
    g.add_argument("--models", "--navigators", dest="navigators", type=_csv("navigators"),
                   default=None, help="navigators (oracle, pacman, nav-gru, nav-react, vis-vgg)")
    g.add_argument("--answerers", type=_csv("answerers"), default=None,
                   help="answerers: qa, evr, qa-question-only or KIND@CHECKPOINT.pt "
                        "(default: the task's)")
    g.add_argument("--methods", type=_csv("methods"), default=None,
                   help="clean and registered attacks (clean is always added)")
    g.add_argument("--eps", type=_int_csv, default=None, help="budgets in /255 (default 32)")
    g.add_argument("--steps", type=positive_int, default=None,
                   help="optimisation iterations of every attack (default: the attack's)")
    g.add_argument("--param", type=_param, action="append", default=[],
                   metavar="METHOD.KEY=VALUE", help="attack parameter (JSON value), repeatable")
    g.add_argument("--sweep", type=_sweep, action="append", default=[],
                   metavar="METHOD.KEY=V1,V2,...",
                   help="ablation: METHOD run with each value of its parameter KEY instead of "
                        "once ('default': without KEY), e.g. spatiotemporal.m=1,2,3,default; "
                        "the report draws the sweep's table and figure (section 5); repeatable")
    g.add_argument("--settings", type=_csv("settings"), default=None,
                   help="black-box settings: own, shadows_msaa, hard, or tokens like "
                        "shadows+msaa4+jpeg75 (default own,hard)")
    g.add_argument("--cross", type=_csv("navigators"), default=None,
                   help="other navigators re-run in each perturbed house (cross-model); "
                        "'all' = every navigator")
    g.add_argument("--no-white", action="store_true",
                   help="skip the white-box closed loop on proxy renders")
    g.add_argument("--gen-questions", type=nonnegative_int, default=None,
                   help="other questions evaluated on each perturbed scene")
    g.add_argument("--gen-starts", type=nonnegative_int, default=None,
                   help="other start points evaluated on each perturbed scene")
    g.add_argument("--image-size", type=image_size, default=None, help="view size (default 224)")
    g.add_argument("--max-steps", type=positive_int, default=None, help="step limit (default 100)")
    r = parser.add_argument_group("how to run")
    r.add_argument("--out", required=True, help="results folder (resumed if it has results)")
    r.add_argument("--workers", type=positive_int, default=None,
                   help="parallel worker processes (with --executor ray and no --ray-address: "
                        "the local Ray instance's CPUs; default: the preset's, quick/paper 2; "
                        "else 1)")
    r.add_argument("--threads", type=positive_int, default=1,
                   help="torch threads per worker (default 1)")
    add_executor_arguments(r, "the units", "rows go to DIR/results.jsonl either way, resumably")
    r.add_argument("--estimate", action="store_true",
                   help="print the unit count and estimated run time; run nothing")
    r.add_argument("--costs", default=None,
                   help="with --estimate: results.jsonl (or its folder) whose measured unit "
                        "costs to scale (default: --out's)")
    r.add_argument("--report-only", action="store_true",
                   help="re-aggregate DIR/results.jsonl into results.json and report.md: "
                        "over the units of DIR/plan.json (the last run's), or with --preset "
                        "[--group] over that grid (e.g. several --group runs into one DIR)")
    r.add_argument("--limit", type=positive_int, default=None,
                   help="run at most this many of the remaining units (then report)")
    r.add_argument("--sample", type=positive_int, default=None, metavar="N",
                   help="run only N units drawn uniformly at random from the whole grid "
                        "(seeded: the same command draws the same N and resumes them); with "
                        "--estimate: the grid's run time from those N units' measured cost, "
                        "with a 95%% interval")
    r.add_argument("--sample-seed", type=nonnegative_int, default=0, metavar="S",
                   help="seed of --sample's draw (default 0)")
    r.add_argument("--shard", default=None, metavar="I/N",
                   help="run only shard I of N (0 <= I < N) of the grid, a seeded random "
                        "split, into its own --out (e.g. one per machine or SLURM array task: "
                        "--shard $SLURM_ARRAY_TASK_ID/16); then --merge the folders")
    r.add_argument("--merge", nargs="+", default=None, metavar="DIR",
                   help="run nothing: copy the rows (and videos) of these results folders "
                        "(the shards of the same grid options) into --out and write the "
                        "grid's report there")
    r.add_argument("--retry-errors", action="store_true",
                   help="run again the units whose stored row is an error (status error in "
                        "report.md); their old rows are removed first")
    r.add_argument("--videos", type=nonnegative_int, default=2, metavar="N",
                   help="clean vs attacked episode videos (DIR/videos/) of the first N "
                        "spatiotemporal units of the main grid (default 2; 0: none)")


def grids_from_args(args):
    """The grids of ``args``: the preset's with the given options, or one grid."""
    from ..bench.grid import Grid, house_list
    from ..bench.presets import NAVIGATORS, preset
    over = {}
    task = args.task
    if task == "nav":
        over.update(task="eqa", target="nav")
    elif task is not None:
        over["task"] = task
    if args.houses is not None:
        over["houses"] = tuple(house_list(args.houses))
    for name in ("spawns", "episodes", "seed", "navigators", "methods", "eps", "settings",
                 "gen_questions", "gen_starts", "image_size", "max_steps"):
        v = getattr(args, name)
        if v is not None:
            over[name] = v
    if args.answerers is not None:
        over["answerers"] = args.answerers
    if args.cross is not None:
        over["cross"] = NAVIGATORS if args.cross == ("all",) else args.cross
    if args.no_white:
        over["white"] = False
    params = {}
    for method, key, value in args.param:
        params.setdefault(method, {})[key] = value
    if args.preset is not None:
        grids = preset(args.preset, **over)
        if args.group is not None:
            grids = _groups(grids, args.group, args.preset)
    elif args.group is not None:
        raise ValueError("--group selects sections of a preset; give --preset too")
    else:
        base = dict(task="eqa", houses=("eval_10000",), spawns=(10,), episodes=1,
                    navigators=("pacman",), methods=("clean", "spatiotemporal"))
        if over.get("task") == "evr" and "navigators" not in over:
            base["navigators"] = ("oracle",)
            base["spawns"] = (6,)
        if over.get("task") == "objectnav":
            base["answerers"] = (None,)
        grids = [Grid(**{**base, **over})]
    out = []
    import dataclasses
    for g in grids:
        p = {m: dict(v) for m, v in g.params.items()}
        for m, kv in params.items():
            p.setdefault(m, {}).update(kv)
        if args.steps is not None:
            for m in g.methods:
                if m != "clean":
                    p.setdefault(m, {})["steps"] = args.steps
        g = dataclasses.replace(g, params=p)
        out += _swept(g, args.sweep) if args.sweep and g.group == "main" else [g]
    _validate(out)
    return out


def _groups(grids, wanted, name) -> list:
    from mjembodied.errors import did_you_mean
    have = list(dict.fromkeys(g.group for g in grids))
    for w in wanted:
        if w not in have:
            hint = did_you_mean(w, have)
            raise ValueError(f"--group: preset {name} has no group {w!r}"
                             f"{'; ' + hint if hint else ''} (groups: {', '.join(have)})")
    return [g for g in grids if g.group in wanted]


def _swept(g, sweeps) -> list:
    """The grid ``g`` with each swept method split off into one grid per value of the sweep
    (the value ``default``: the method's run without the parameter)."""
    import dataclasses
    swept = {}
    for method, key, values in sweeps:
        if method not in g.methods:
            raise ValueError(f"--sweep {method}.{key}: {method!r} is not among --methods "
                             f"({', '.join(g.methods)}); add it there")
        base = dict(g.params.get(method, {}))
        for v in values:
            p = {k: x for k, x in base.items() if k != key} | ({} if v == "default" else {key: v})
            swept.setdefault(method, []).append(p)
    out = [dataclasses.replace(g, methods=tuple(m for m in g.methods if m not in swept))]
    for method, variants in swept.items():
        out += [dataclasses.replace(g, methods=(method,), params={**g.params, method: p})
                for p in variants]
    return out


def _validate(grids) -> None:
    from mjembodied.errors import did_you_mean

    from ..agents import NAVIGATORS
    from ..attacks import available
    attacks = available()
    navs = ("oracle",) + tuple(NAVIGATORS)
    for g in grids:
        for m in g.methods:
            if m != "clean" and m not in attacks:
                hint = did_you_mean(m, attacks + ["clean"])
                raise ValueError(f"--methods: unknown method {m!r}{'; ' + hint if hint else ''} "
                                 f"(methods: clean, {', '.join(attacks)})")
        for n in tuple(g.navigators) + tuple(g.cross):
            if n not in navs:
                hint = did_you_mean(n, list(navs))
                raise ValueError(f"--models / --cross: unknown navigator {n!r}"
                                 f"{'; ' + hint if hint else ''} (navigators: {', '.join(navs)})")


def run(args) -> int:
    import sys
    from pathlib import Path

    from ..bench import all_units, make_executor, run_benchmark
    from ..bench.runner import finish

    check_executor(args)
    out = Path(args.out)
    command = "mjembodied benchmark " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else None
    if args.report_only:  # over DIR/plan.json, or over the preset (sections run into DIR)
        units = all_units(grids_from_args(args)) if args.preset is not None else None
        res = finish(out, units, meta=None if units is None else
                     {"preset": args.preset, "command": command})
        _print_summary(res, out)
        return 0
    from ..bench.presets import WORKERS
    if args.workers is None:
        args.workers = WORKERS.get(args.preset, 1)
    units = all_units(grids_from_args(args))
    meta = {"preset": args.preset, "command": command, "workers": args.workers,
            "executor": args.executor}
    if args.merge is not None:
        return _merge(units, out, args, meta)
    if args.shard is not None:
        from ..bench.shard import parse_shard, shard
        index, count = parse_shard(args.shard)
        units = shard(units, index, count)
        meta["shard"] = f"{index}/{count}"
    if args.estimate:
        return _estimate(units, args)
    print(f"{len(units)} units -> {out}", file=sys.stderr, flush=True)
    executor = make_executor(args.executor, args.workers, args.threads, address=args.ray_address,
                             isolate=True)  # a native crash of a unit is retried, not fatal
    summary = run_benchmark(units, out, executor=executor, meta=meta, limit=args.limit,
                            videos=args.videos,
                            sample=None if args.sample is None else (args.sample, args.sample_seed),
                            retry_errors=args.retry_errors)
    print(f"ran {summary['ran']} units in {summary['wall_s']:.0f} s "
          f"({summary['already_done']} were done before)", file=sys.stderr)
    _print_summary(summary["results"], out)
    return 0


def _merge(units, out, args, meta) -> int:
    import sys

    from ..bench.runner import finish
    from ..bench.shard import merge
    from ..bench.store import ResultsStore
    from ..bench.videos import make_videos
    if args.shard is not None or args.sample is not None or args.limit is not None:
        raise ValueError("--merge runs nothing: give it the whole grid's options, without "
                         "--shard, --sample or --limit")
    c = merge(out, units, args.merge, meta)
    print(f"merged {c['merged']} rows from {len(c['sources'])} folders into {out} "
          f"({c['kept']} already there kept; {c['outside']} rows of other grids left out)",
          file=sys.stderr)
    if c["outside"]:
        print("  rows of other grids: were those folders run with other options? give "
              "--merge the same grid options (--preset, --group, ...) as the shards",
              file=sys.stderr)
    if args.videos:
        make_videos(out, units, ResultsStore(out).rows(), args.videos,
                    log=lambda text: print(text, file=sys.stderr, flush=True),
                    threads=args.threads)
    _print_summary(finish(out, units, meta=meta), out)
    return 0


def _estimate(units, args) -> int:
    from pathlib import Path

    from ..bench.estimate import estimate
    from ..bench.store import RESULTS, read_rows
    src = Path(args.costs or args.out)
    src = src / RESULTS if src.is_dir() else src
    if not src.is_file():
        raise FileNotFoundError(f"--costs: no {RESULTS} at {src}; run a preset first (e.g. "
                                "--preset quick --out DIR) and pass --costs DIR")
    rows = read_rows(src)
    est = estimate(units, rows, workers=args.workers)
    from ..bench.runner import _fmt
    print(f"{est['units']} units; estimated {_fmt(est['cpu_s'])} CPU = {_fmt(est['wall_s'])} "
          f"wall with {est['workers']} worker(s) on idle cores (costs from {src})")
    for m, d in sorted(est["per_method"].items()):
        print(f"  {m:36s} {d['units']:6d} units  {_fmt(d['cpu_s']):>8s} CPU")
    if est["unmeasured"]:
        print(f"  not measured in {src} (assumed: a +class its method's plain cost, "
              f"else the mean attack cost per iteration): "
              f"{', '.join(est['unmeasured'])}")
    ran = src if args.costs is None else Path(args.out) / RESULTS
    done = {r["key"] for r in (rows if ran == src else read_rows(ran))}
    left = [u for u in units if u.key not in done]
    if len(left) < len(units):
        from ..bench.estimate import unit_cpu_s
        cpu = sum(unit_cpu_s(u, est["calibration"]) for u in left)
        print(f"in {args.out}: {len(units) - len(left)} of these units done; the other "
              f"{len(left)}: " + (f"{_fmt(cpu)} CPU = {_fmt(cpu / est['workers'])} wall"
                                   if left else "none"))
    if args.sample is not None:
        from ..bench.sample import sampled_estimate
        s = sampled_estimate(units, args.sample, args.sample_seed, rows, args.workers)
        lo, hi = s["cpu_ci"]
        part = "" if s["measured"] == s["sampled"] else \
            f" (only {s['measured']} of {s['sampled']} run: the first in plan order, not uniform)"
        print(f"from the --sample of {s['sampled']} (seed {args.sample_seed}), measured "
              f"{s['measured']}{part}: {s['mean_cpu_s']:.1f} CPU s a unit -> {_fmt(s['cpu_s'])} "
              f"CPU [95 % {_fmt(lo)}, {_fmt(hi)}] = {_fmt(s['wall_s'])} wall with "
              f"{s['workers']} worker(s)")
    return 0


def _print_summary(res, out) -> None:
    from pathlib import Path
    cells = [c for c in res["table1"] if c["group"] == "main" and c["spawn"] == "all"]
    if cells:
        from ..bench.report import closed_loop_boxes  # open loop: report.md
        boxes = closed_loop_boxes(cells)
        print("accuracy, all spawns pooled (n): " + " / ".join(boxes))
        fields = ("task", "target", "navigator", "answerer", "label")
        for key in dict.fromkeys(tuple(c[f] for f in fields) for c in cells):
            vals = []
            for b in boxes:
                c = next((c for c in cells if tuple(c[f] for f in fields) == key
                          and c["box"] == b), None)
                a = c and c["accuracy"]
                vals.append("n/a" if not a else f"{100 * a['p']:.0f} % ({a['n']})")
            task, target, nav, ans, label = key
            model = f"{nav} + {ans}" if ans else nav
            print(f"  {task}/{target} {model:16s} {label:24s} " + " / ".join(vals))
    u = res["units"]
    print(f"units: {u['ok']} ok, {u['skipped']} skipped, {u['error']} failed"
          + (f"; {u['outside_plan']} rows of other grids in results.jsonl left out"
             if u.get("outside_plan") else ""))
    from ..bench.claims import claims, tally
    rows = claims(res)
    if any(r["holds"] is not None for r in rows):
        print(f"the paper's claims: {tally(rows)} (report.md, first table)")
    print(f"wrote {Path(out) / 'results.json'} and {Path(out) / 'report.md'}")

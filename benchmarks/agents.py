"""Clean competence of the shipped agents on evaluation houses (seeds never used in training).

Prints (and with --out writes as JSON + Markdown) a table laid out like the "Clean" rows of
Table 1 of the paper: for every navigator × spawn distance T₋10 / T₋30 / T₋50, d_T, d_Δ,
d_min (geodesic metres, mean ± 95 % CI half-width) and QA accuracy after that navigation
(Wilson 95 % CI), with the episode count; plus QA accuracy with oracle navigation, the
question-only baseline and the answer prior on the same episodes, and EVR accuracy.

  python -m benchmarks.agents                       # 24 evaluation houses, 9 episodes each
                                                    # per navigator, 27 for oracle-nav QA
  python -m benchmarks.agents --houses 4 --per-house 3 --qa-per-house 3 --navigators pacman   # smoke test

Every (house, navigator) uses an environment with the same seed, so all navigators and the
oracle face the same questions from the same spawns.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import mjembodied  # noqa: F401  (selects the GL backend)
from mjembodied import agents, houses
from mjembodied.episode import ModelAgent, OracleAgent, run_episode
from mjembodied.agents.training import simdata
from mjembodied.agents.training.stats import mean_ci, wilson

from mjembodied.nav.planner import PlanningError  # noqa: E402
from mjembodied.nav.world import SpawnError  # noqa: E402

if not __package__:  # run as a file: the sibling import below needs the package
    raise SystemExit("run it as a module from the repository root: python -m benchmarks.agents")
from benchmarks.spawn_geometry import SPAWNS, spawn_list  # noqa: E402

SKIPPED: dict = {}  # episodes whose reset found no usable target / plan, per task
PRIOR = None  # the EQA answer prior the QA model was trained under (entropy balancing)


def _env(task, folder, seed):
    from mjembodied.env import load
    kwargs = {"answer_prior": PRIOR} if task == "eqa" and PRIOR is not None else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load(task, house=str(folder), seed=seed, **kwargs)


def _episodes(task, folder, seed, per_house, spawns, navigator=None, answerers=()):
    """Run ``per_house`` episodes; returns one record per episode with every answerer's
    prediction (the first answerer's through the environment, the rest on the same frames)."""
    env = _env(task, folder, seed)
    out = []
    try:
        for k in range(per_house):
            spawn = spawns[k % len(spawns)]
            try:
                agent = OracleAgent(_Multi(answerers)) if navigator is None else \
                    ModelAgent(navigator, _Multi(answerers))
                rec = run_episode(env, agent, spawn_steps=spawn).record
            except (SpawnError, PlanningError):  # no usable target at this distance here
                SKIPPED[task] = SKIPPED.get(task, 0) + 1
                continue
            out.append(rec)
    finally:
        env.close()
    return out


class _Multi:
    """An answerer (see :mod:`mjembodied.episode.agents`) that answers with the first model
    and records every model's answer on the same frames."""

    uses_question = True
    kind = "multi"

    def __init__(self, models):
        self.models = list(models)
        self.last = {}
        self.uses_box = any(m.uses_box for _, m in self.models)

    def answer(self, frames, question, box=None):
        self.last = {name: m.answer(frames, question if m.uses_question else None,
                                    **({"box": box} if m.uses_box else {})) for name, m in self.models}
        return self.last[self.models[0][0]] if self.models else None


def _prior_answer(prior, question, qtype):
    counts = prior["by_text"].get(question) or prior["by_type"].get(qtype) or prior["overall"]
    return max(sorted(counts), key=lambda a: counts[a])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--houses", type=int, default=24, help="evaluation houses (default 24)")
    ap.add_argument("--per-house", type=int, default=9, help="EQA episodes per house and navigator (default 9)")
    ap.add_argument("--other-per-house", type=int, default=None,
                    help="EQA episodes per house for navigators other than PACMAN (default: --per-house)")
    ap.add_argument("--qa-per-house", type=int, default=27,
                    help="EQA episodes per house for QA with oracle navigation and its baselines (default 27: "
                         "with N ≤ 27 the first N a house are the same episodes; 648 resets, about 2.5 min)")
    ap.add_argument("--evr-per-house", type=int, default=9, help="EVR episodes per house (default 9)")
    ap.add_argument("--navigators", default=",".join(agents.NAVIGATORS))
    ap.add_argument("--split", default="test", choices=["test", "val"],
                    help="test = evaluation houses (the reported figures); val = validation houses (development)")
    ap.add_argument("--skip", default="", help="comma list of parts to skip: qa, nav, evr")
    ap.add_argument("--checkpoints", metavar="DIR",
                    help="load DIR/<model>.pt where it exists (e.g. the output of `mjembodied train`) "
                         "instead of the shipped checkpoint")
    ap.add_argument("--spawns", type=spawn_list, default=SPAWNS,
                    help="navigators' spawn distances N, in oracle actions (default 10,30,50; 7,15,29 start "
                         "as far as the paper's T-10 / T-30 / T-50, see benchmarks/spawn_geometry.py)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", help="folder for agents_benchmark.json / .md")
    ap.add_argument("--merge", nargs="+", metavar="JSON",
                    help="only combine the tables of earlier runs (agents_benchmark.json files)")
    args = ap.parse_args(argv)
    spawns = args.spawns
    if args.merge:
        return _merge(args.merge, args.out)
    torch.set_num_threads(args.threads)
    t0 = time.time()
    folders = [houses.path(s) for s in simdata.split_seeds(args.split, args.houses)]
    skip = {p.strip() for p in args.skip.split(",") if p.strip()}
    def load(name):
        path = Path(args.checkpoints) / f"{name}.pt" if args.checkpoints else None
        return agents.load(name, path=path if path is not None and path.is_file() else None)

    qa, blind, evr = load("qa"), load("qa-question-only"), load("evr")
    prior = qa.metrics["answer_prior"]
    global PRIOR
    from mjembodied.env.questions import AnswerPrior
    PRIOR = AnswerPrior.from_json(qa.metrics["balancing_prior"])
    seeds = [args.seed * 100003 + i for i in range(len(folders))]

    results = {"houses": [f.name for f in folders], "rows": {}, "settings": vars(args)}
    # --- QA with oracle navigation, question-only baseline, answer prior
    recs = []
    for f, s in tqdm(list(zip(folders, seeds)) if "qa" not in skip else [], desc="oracle nav + QA", unit="house"):
        m = _Multi([("qa", qa), ("blind", blind)])
        env = _env("eqa", f, s)
        try:
            for k in range(args.qa_per_house):
                try:
                    r = run_episode(env, OracleAgent(m), spawn_steps=SPAWNS[k % 3]).record
                except (SpawnError, PlanningError):
                    SKIPPED["eqa"] = SKIPPED.get("eqa", 0) + 1
                    continue
                r["blind"] = m.last["blind"]
                r["prior"] = _prior_answer(prior, r["question"], r["question_type"])
                recs.append(r)
        finally:
            env.close()
    results["rows"]["qa_oracle_nav"] = _acc([r["prediction"] == r["answer"] for r in recs])
    results["rows"]["qa_question_only"] = _acc([r["blind"] == r["answer"] for r in recs])
    results["rows"]["answer_prior"] = _acc([r["prior"] == r["answer"] for r in recs])
    results["qa_by_type"] = {t: _acc([r["prediction"] == r["answer"] for r in recs if r["question_type"] == t])
                             for t in sorted({r["question_type"] for r in recs})}
    # --- navigators
    for name in [n.strip() for n in args.navigators.split(",") if n.strip() and "nav" not in skip]:
        nav = load(name)
        recs_n = []
        for f, s in tqdm(list(zip(folders, seeds)), desc=name, unit="house"):
            per = args.per_house if name == "pacman" or args.other_per_house is None else args.other_per_house
            recs_n += _episodes("eqa", f, s, per, spawns, nav, [("qa", qa)])
        results["rows"][name] = {f"T-{sp}": _nav_row([r for r in recs_n if r["spawn_steps"] == sp]) for sp in spawns}
    # --- EVR (oracle navigation from the EVR spawn)
    recs_e = []
    for f, s in tqdm(list(zip(folders, seeds)) if "evr" not in skip else [], desc="evr", unit="house"):
        recs_e += _episodes("evr", f, s, args.evr_per_house, (6,), None, [("evr", evr)])
    results["rows"]["evr"] = _acc([r["correct"] for r in recs_e])
    results["seconds"] = time.time() - t0
    results["skipped_resets"] = dict(SKIPPED)
    table = _markdown(results)
    print(table)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "agents_benchmark.json").write_text(json.dumps(results, indent=1) + "\n")
        (out / "agents_benchmark.md").write_text(table + "\n")
    return 0


def _merge(paths, out) -> int:
    runs = [json.loads(Path(p).read_text()) for p in paths]
    res = {"houses": runs[0]["houses"], "rows": {}, "qa_by_type": {}, "seconds": 0.0,
           "settings": [r["settings"] for r in runs]}
    for r in runs:
        if r["houses"] != res["houses"]:
            raise SystemExit(f"cannot merge runs over different houses: {r['houses'][:3]}.. vs {res['houses'][:3]}..")
        if _run_spawns(r) != _run_spawns(runs[0]):
            raise SystemExit(f"cannot merge runs with different --spawns: {_run_spawns(r)} vs {_run_spawns(runs[0])}")
        res["rows"].update({k: v for k, v in r["rows"].items() if not (isinstance(v, dict) and v.get("n") == 0)})
        res["qa_by_type"].update(r.get("qa_by_type") or {})
        res["seconds"] += r["seconds"]
    table = _markdown(res)
    print(table)
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "agents_benchmark.json").write_text(json.dumps(res, indent=1) + "\n")
        (Path(out) / "agents_benchmark.md").write_text(table + "\n")
    return 0


def _run_spawns(run) -> tuple:
    """The navigator spawns of an agents_benchmark.json run (merged runs: of their first part)."""
    settings = run["settings"][0] if isinstance(run["settings"], list) else run["settings"]
    spawns = settings.get("spawns", SPAWNS)
    return spawn_list(spawns) if isinstance(spawns, str) else tuple(spawns)


def _acc(flags):
    flags = list(flags)
    p, lo, hi = wilson(sum(flags), len(flags))
    return {"accuracy": p, "ci": [lo, hi], "n": len(flags)}


def _nav_row(recs):
    row = {"n": len(recs)}
    for key in ("d_T", "d_delta", "d_min"):
        row[key] = mean_ci(r[key] for r in recs)
    row.update({"qa": _acc([r["correct"] for r in recs]),
                "stop_rate": float(np.mean([r["stopped"] for r in recs])) if recs else float("nan"),
                "steps": float(np.mean([r["steps"] for r in recs])) if recs else float("nan")})
    return row


def _pct(a):
    return f"{100 * a['accuracy']:.1f} % [{100 * a['ci'][0]:.1f}, {100 * a['ci'][1]:.1f}] (n={a['n']})"


def _markdown(res) -> str:
    rows = res["rows"]
    navs = [name for name in agents.NAVIGATORS if name in rows]
    spawns = " / ".join(rows[navs[0]]) if navs else "T-10 / T-30 / T-50"
    lines = [f"| navigator | d_T (m) {spawns} | d_Δ (m) | d_min (m) | QA accuracy | n | stop rate |",
             "|---|---|---|---|---|---|---|"]
    for name in navs:
        r = list(rows[name].values())

        def cell(key):
            return " / ".join(f"{x[key][0]:.2f}±{x[key][1]:.2f}" for x in r)
        stops = " / ".join(f"{x['stop_rate']:.2f}" for x in r)
        acc = " / ".join(f"{100 * x['qa']['accuracy']:.1f} [{100 * x['qa']['ci'][0]:.0f}–{100 * x['qa']['ci'][1]:.0f}]" for x in r)
        lines.append(f"| {name} (clean) | {cell('d_T')} | {cell('d_delta')} | {cell('d_min')} | {acc} % | "
                     f"{' / '.join(str(x['n']) for x in r)} | {stops} |")
    answering = [f"| {label} | {_pct(rows[key])} |" for key, label in (
        ("qa_oracle_nav", "QA model"), ("qa_question_only", "question-only baseline (LSTM)"),
        ("answer_prior", "answer prior (most frequent training answer per question)"),
        ("evr", "EVR model (category of the target)")) if rows.get(key, {}).get("n")]  # skipped parts: none
    if answering:
        lines += ["", "| answering (oracle navigation; QA: last 5 frames, EVR: first + last 4 and the target box) "
                  "| accuracy [95 % CI] |", "|---|---|"] + answering
    if res.get("qa_by_type"):
        lines += ["", "QA (oracle nav) by question type: " + ", ".join(f"{t}: {_pct(a)}" for t, a in res["qa_by_type"].items())]
    seeds = [h.split("-")[0] for h in res["houses"]]  # folder names start with the house seed
    lines.append(f"\n{len(seeds)} houses (seeds {seeds[0]}–{seeds[-1]}), {res['seconds']:.0f} s")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())

"""Vanilla vs Gaussian-noise-trained (GT) vs adversarially trained (AT) QA models, clean,
under noise and under white-box attacks, on the same evaluation episodes (issue 22, report
item 4; the paper's Table 5).

Episodes are those of ``python -m benchmarks.agents`` (QA with oracle navigation): the
evaluation houses (seeds 10000+, never trained on), ``--per-house`` episodes a house from
T₋10 / T₋30 / T₋50 in turn, the environment seeded as there, the answer prior the QA model
was balanced with. Every model answers the same last 5 frames:

* ``clean``: the MuJoCo frames;
* ``noise``: the frames with Gaussian pixel noise σ = ``--sigma`` (0.38), clipped to [0, 1],
  one draw per episode shared by every model (the GT training perturbation);
* ``attack:<method>`` (the first ``--attack-per-house`` episodes of the first
  ``--attack-houses`` houses, i.e. T₋10 as in the paper's AT experiment): the attack
  (``mjembodied.attacks.get(method, eps=--eps/255)``, its other defaults) optimised against
  *that* model (white box, as the paper attacks each model), then evaluated open loop:
  ``proxy`` = the victim on proxy renders of the attacked scene (white box), ``mujoco`` =
  on MuJoCo renders with the textures written back (black box). An attack that finds
  nothing to perturb in view (ValueError) leaves the scene clean: the clean answer counts,
  and the row says ``unattackable``. ``gaussian`` is the paper's "Gaussian" column: σ = 0.38
  noise on the visible objects' textures, clipped to the same ε.

The episodes are simulated once and cached under ``OUT/episodes/`` (records and frames;
an attack re-creates its house's environment and the scene from the cached record). Results
are appended per (episode, model, condition) to ``OUT/results.jsonl`` (keyed by the
checkpoint's digest): a killed run resumes without repeating finished units, and runs for
other models (also concurrent ones, once the episodes are cached) add to it; then
``OUT/qa_robust.md`` / ``.json`` summarise (accuracy, Wilson 95 % CI, n).

  python -m benchmarks.qa_robust --out runs/qa_robust                   # qa, qa-gt, qa-at
  python -m benchmarks.qa_robust --models qa --houses 2 --per-house 3 --attack-houses 1 --out /tmp/q   # smoke

Cost on 2 cores (alone; 3–4× more wall time when ~7 jobs share them): ~1.3 s an episode,
once, ~0.2 s an episode and model (clean + noise); per attacked episode and model ~18 s for
pgd (60 steps), ~70 s for spatiotemporal (60 steps, EOT), a few for gaussian.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import mjembodied  # noqa: F401  (selects the GL backend)
from mjembodied import agents, houses
from mjembodied.agents.answerers import frame_rows
from mjembodied.agents.training import simdata
from mjembodied.agents.training.stats import wilson
from mjembodied.nav.planner import PlanningError
from mjembodied.nav.world import SpawnError

if not __package__:
    raise SystemExit("run it as a module from the repository root: python -m benchmarks.qa_robust")
from benchmarks.spawn_geometry import SPAWNS  # noqa: E402


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def load_models(names, checkpoints=()) -> dict:
    """``{name: (model, digest)}``, each from the first ``DIR/<name>.pt`` of the folders
    ``checkpoints`` that has one, else the shipped checkpoint; encoders laid out channels-last
    (the same values, faster)."""
    out = {}
    for name in names:
        found = [Path(d) / f"{name}.pt" for d in checkpoints or () if (Path(d) / f"{name}.pt").is_file()]
        path = found[0] if found else agents.checkpoint_path(name)
        model = agents.load(name, path=path)
        model.encoder.to(memory_format=torch.channels_last)
        out[name] = (model, file_digest(path))
    return out


def noisy(frames: np.ndarray, sigma: float, seed: int) -> torch.Tensor:
    """float32 (5, H, W, 3): uint8 ``frames`` + N(0, sigma) noise (seeded), clipped to [0, 1]."""
    from mjembodied.agents.training.robust import gaussian_frames
    x = torch.from_numpy(np.ascontiguousarray(frames)).float() / 255.0
    return gaussian_frames(x, sigma, torch.Generator().manual_seed(int(seed)))


def read_done(path: Path) -> tuple[list, set]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []
    return rows, {(r["house"], r["k"], r["digest"], r["condition"]) for r in rows}


def _env(folder: Path, seed: int, prior):
    from mjembodied.env import load as load_env
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_env("eqa", house=str(folder), seed=seed, answer_prior=prior)


def episodes(out: Path, args, prior) -> dict:
    """The evaluation episodes, simulated once and cached in ``OUT/episodes/``: per house
    ``<house>.npz`` with the last 5 frames of each episode ``(E, 5, H, W, 3)`` uint8 and its
    record (JSON), plus every frame of the attacked episodes. Returns ``{house: {"folder",
    "seed", "k": [...], "last": array, "records": [...], "frames": {k: array}}}``."""
    from mjembodied.episode import OracleAgent, run_episode
    cache = out / "episodes"
    cache.mkdir(parents=True, exist_ok=True)
    folders = [houses.path(s) for s in simdata.split_seeds("test", args.houses)]
    seeds = [args.seed * 100003 + i for i in range(len(folders))]  # as benchmarks.agents
    data = {}
    for h, (folder, seed) in enumerate(tqdm(list(zip(folders, seeds)), desc="episodes", unit="house")):
        path = cache / f"{folder.name}.npz"
        attacked = args.attack_per_house if h < args.attack_houses else 0
        if path.is_file():
            with np.load(path, allow_pickle=False) as z:
                blob = {k: z[k] for k in z.files}
            if int(blob["per_house"]) == args.per_house and int(blob["attacked"]) >= attacked:
                data[folder.name] = _unpack(blob, folder, seed)
                continue
        env = _env(folder, seed, prior)
        ks, last, records, full = [], [], [], {}
        try:
            for k in range(args.per_house):
                try:
                    ep = run_episode(env, OracleAgent(), spawn_steps=SPAWNS[k % 3], keep_frames=True)
                except (SpawnError, PlanningError):
                    continue
                frames = np.asarray(ep.frames, dtype=np.uint8)
                ks.append(k)
                last.append(frames[frame_rows(len(frames))])
                records.append(json.dumps(ep.record))
                if k < attacked:
                    full[f"frames_{k}"] = frames
        finally:
            env.close()
        blob = {"k": np.array(ks), "last": np.stack(last), "records": np.array(records),
                "per_house": np.array(args.per_house), "attacked": np.array(attacked), **full}
        tmp = path.with_name(f".{path.stem}.tmp.npz")
        np.savez(tmp, **blob)
        tmp.replace(path)
        data[folder.name] = _unpack(blob, folder, seed)
    return data


def _unpack(blob: dict, folder: Path, seed: int) -> dict:
    return {"folder": folder, "seed": seed, "k": blob["k"].tolist(), "last": blob["last"],
            "records": [json.loads(str(r)) for r in blob["records"]],
            "frames": {int(k.split("_")[1]): v for k, v in blob.items() if k.startswith("frames_")}}


def run(args) -> Path:
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    names = [n.strip() for n in args.models.split(",") if n.strip()]
    models = load_models(names, args.checkpoints)
    methods = [m.strip() for m in args.attacks.split(",") if m.strip()]
    from mjembodied.env.questions import AnswerPrior
    prior = AnswerPrior.from_json(models[names[0]][0].metrics["balancing_prior"])
    data = episodes(out, args, prior)
    _, done = read_done(results)
    with open(results, "a") as log:
        def record(row):
            log.write(json.dumps(row) + "\n")
            log.flush()
            done.add((row["house"], row["k"], row["digest"], row["condition"]))

        for h, (house, d) in enumerate(tqdm(list(data.items()), desc="models", unit="house")):
            env = None
            try:
                for i, (k, rec) in enumerate(zip(d["k"], d["records"])):
                    conds = ["clean", "noise"] + ([f"attack:{m}" for m in methods] if k in d["frames"] else [])
                    base = {"house": house, "k": k, "spawn": SPAWNS[k % 3], "question": rec["question"],
                            "question_type": rec.get("question_type"), "answer": rec["answer"]}
                    noise = noisy(d["last"][i], args.sigma, d["seed"] * 1000 + k)
                    for name in names:
                        model, digest = models[name]
                        for cond in conds:
                            if (house, k, digest, cond) in done:
                                continue
                            row = dict(base, model=name, digest=digest, condition=cond)
                            if cond in ("clean", "noise"):
                                x = torch.from_numpy(d["last"][i]) if cond == "clean" else noise
                                row["prediction"] = model.answer(x, rec["question"])
                                row["correct"] = row["prediction"] == rec["answer"]
                            else:
                                env = env or _env(d["folder"], d["seed"], prior)
                                row.update(_attack(cond.split(":", 1)[1], env, rec, d["frames"][k], model, args))
                            record(row)
            finally:
                if env is not None:
                    env.close()
    return summarise(out, names, models, args)


def _attack(method, env, rec, frames, model, args) -> dict:
    from mjembodied import attacks
    t0 = time.time()
    scene = attacks.AttackScene.from_episode(env, rec, victim=model, frames=frames)
    try:
        result = attacks.get(method, eps=args.eps / 255, seed=args.seed)(scene)
    except ValueError as exc:  # nothing it may perturb is in view: the scene stays clean
        ok = scene.predict(scene.frames[scene.steps_used])[1]
        return {"clean_proxy": None, "clean_mujoco": ok, "proxy": ok, "mujoco": ok, "prediction": None,
                "seconds": time.time() - t0, "unattackable": str(exc)}
    ev = result.evaluation
    return {"clean_proxy": ev["clean"]["proxy"]["correct"], "clean_mujoco": ev["clean"]["mujoco"]["correct"],
            "proxy": ev["attacked"]["proxy"]["correct"], "mujoco": ev["attacked"]["mujoco"]["correct"],
            "prediction": ev["attacked"]["mujoco"]["prediction"], "seconds": time.time() - t0,
            "max_change": result.max_change(), "objects": list(result.objects or [])}


def _acc(flags) -> dict:
    flags = [bool(f) for f in flags]
    p, lo, hi = wilson(sum(flags), len(flags))
    return {"accuracy": p, "ci": [lo, hi], "n": len(flags)}


def _pct(a: dict) -> str:
    if not a["n"]:
        return "—"
    return f"{100 * a['accuracy']:.1f} [{100 * a['ci'][0]:.0f}–{100 * a['ci'][1]:.0f}] (n={a['n']})"


def summarise(out: Path, names, models, args) -> Path:
    rows, _ = read_done(out / "results.jsonl")
    by = defaultdict(list)
    digests = {models[n][1] for n in names}
    for r in rows:
        if r["digest"] in digests:
            by[(r["model"], r["condition"])].append(r)
    conds = ["clean", "noise"] + sorted({c for (_, c) in by if c.startswith("attack:")})
    table = {}
    for name in names:
        t = {"clean": _acc(r["correct"] for r in by[(name, "clean")]),
             "noise": _acc(r["correct"] for r in by[(name, "noise")])}
        attacked_keys = {(r["house"], r["k"]) for c in conds if c.startswith("attack:") for r in by[(name, c)]}
        t["clean_on_attacked"] = _acc(r["correct"] for r in by[(name, "clean")] if (r["house"], r["k"]) in attacked_keys)
        for c in conds:
            if c.startswith("attack:"):
                t[c] = {"proxy": _acc(r["proxy"] for r in by[(name, c)]),
                        "mujoco": _acc(r["mujoco"] for r in by[(name, c)]),
                        "seconds": float(np.mean([r["seconds"] for r in by[(name, c)]])) if by[(name, c)] else None}
        table[name] = t
    first = {(r["house"], r["k"]): r["correct"] for r in by[(names[0], "clean")]}
    for name in names[1:]:
        pairs = [(r["correct"], first[(r["house"], r["k"])]) for r in by[(name, "clean")] if (r["house"], r["k"]) in first]
        table[name]["clean_vs_first"] = {"right_where_first_wrong": sum(a and not b for a, b in pairs),
                                         "wrong_where_first_right": sum(b and not a for a, b in pairs), "n": len(pairs)}
    attack_conds = [c for c in conds if c.startswith("attack:")]
    head = ["model", "clean", f"noise σ={args.sigma}", "clean (attacked episodes)"]
    head += [f"{c[7:]} {where}" for c in attack_conds for where in ("white box (proxy)", "black box (MuJoCo)")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in names:
        t = table[name]
        paired = t.get("clean_vs_first")
        clean = _pct(t["clean"]) + (f", +{paired['right_where_first_wrong']} / −{paired['wrong_where_first_right']} "
                                    f"vs {names[0]}" if paired else "")
        cells = [f"{name} `{models[name][1]}`", clean, _pct(t["noise"]), _pct(t["clean_on_attacked"])]
        cells += [_pct(t[c][w]) for c in attack_conds for w in ("proxy", "mujoco")]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(f"\nQA accuracy in % [Wilson 95 % CI] (n); {args.houses} evaluation houses, {args.per_house} "
                 f"oracle-navigation episodes a house; attacks at ε = {args.eps:g}/255 against each model "
                 f"(white box) on the first {args.attack_per_house} episode(s) (T₋10) of "
                 f"{min(args.attack_houses, args.houses)} houses. `+a / −b vs {names[0]}`: episodes this model "
                 f"answers right where {names[0]} is wrong / the reverse (paired, same frames).")
    md = "\n".join(lines)
    (out / "qa_robust.md").write_text(md + "\n")
    (out / "qa_robust.json").write_text(json.dumps({"table": table, "settings": vars(args),
                                                     "digests": {n: models[n][1] for n in names}}, indent=1) + "\n")
    print(md)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default="qa,qa-gt,qa-at", help="QA models (default qa,qa-gt,qa-at)")
    ap.add_argument("--checkpoints", metavar="DIR", nargs="+", default=[],
                    help="load DIR/<model>.pt where it exists (first DIR that has it) instead of the shipped one")
    ap.add_argument("--houses", type=int, default=24, help="evaluation houses (default 24)")
    ap.add_argument("--per-house", type=int, default=27, help="episodes a house (default 27, as benchmarks.agents)")
    ap.add_argument("--attacks", default="pgd,spatiotemporal,gaussian",
                    help="attack methods (default pgd,spatiotemporal,gaussian)")
    ap.add_argument("--attack-houses", type=int, default=20, help="houses whose first episodes are attacked (default 20)")
    ap.add_argument("--attack-per-house", type=int, default=1, help="attacked episodes a house (default 1: T-10)")
    ap.add_argument("--eps", type=float, default=32.0, help="attack budget in /255 units (default 32)")
    ap.add_argument("--sigma", type=float, default=0.38, help="pixel noise std of the noise condition (default 0.38)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", required=True, help="folder for results.jsonl, qa_robust.md / .json")
    ap.add_argument("--summary", action="store_true", help="only summarise OUT/results.jsonl")
    args = ap.parse_args(argv)
    if args.summary:
        names = [n.strip() for n in args.models.split(",") if n.strip()]
        summarise(Path(args.out), names, load_models(names, args.checkpoints), args)
        return 0
    run(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Attack quality: how often each registered attack flips correctly answered EQA episodes.

Episodes: oracle-navigated (or ``--agent NAVIGATOR``) EQA episodes of the evaluation houses
(the shipped ``eval_1000x`` first, then generated evaluation seeds 10005, …), answered by
the QA model; only those it answers right on the clean MuJoCo frames are attacked, until
``--episodes`` of them. Per episode, attack and budget, success (the answer flipped) is
measured

* **white box** — the QA model on proxy renders of the recorded views with the attack;
* **MuJoCo** — on MuJoCo re-renders of the same views with the textures written back;
* **closed loop** — the agent re-run in the perturbed MuJoCo house from the same spawn (it
  navigates, sees its own frames, answers); with the oracle the walk is the recorded one;
* **hard** (``--hard``) — MuJoCo re-renders of the recorded views under a harder black box
  than the attack saw: every light casting shadows (2048² maps), 4× MSAA and the textures
  JPEG-compressed at ``--jpeg`` (75) — counted over the episodes still answered right
  there clean.

Rates come with Wilson 95 % intervals and episode counts. Results are appended per
(episode, method, budget) to ``OUT/attack_quality.jsonl`` and a killed run resumes where it
stopped (done rows are skipped); ``OUT/attack_quality.json`` holds the summary.

Methods: every registered attack by default (``mjembodied.attacks.available()``), or
``--methods a,b:key=value:key=value`` (parameters after colons, e.g.
``spatiotemporal:transfer_eot=true``).

    python -m benchmarks.attack_quality --episodes 40 --eps 32,8 --out /tmp/quality
    python -m benchmarks.attack_quality --episodes 5 --methods spatiotemporal --eps 32 \\
        --hard --out /tmp/quality_dev
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import mjembodied  # noqa: F401  (selects the headless GL backend before mujoco loads)
import numpy as np
import torch

SHIPPED = ["eval_10000", "eval_10001", "eval_10002", "eval_10003", "eval_10004"]


def parse_methods(text: str | None) -> list[tuple[str, str, dict]]:
    """``"a,b:k=v:k2=v2"`` → [(label, name, params)]; None → every registered attack."""
    from mjembodied import attacks
    if not text:
        return [(n, n, {}) for n in attacks.available()]
    out = []
    for spec in text.split(","):
        name, *kvs = spec.strip().split(":")
        params = {}
        for kv in kvs:
            key, _, val = kv.partition("=")
            try:
                params[key] = json.loads(val)
            except json.JSONDecodeError:
                params[key] = val
        attacks.attack_class(name)  # unknown names fail here, with a suggestion
        out.append((spec.strip(), name, params))
    return out


def house_list(args) -> list[str]:
    if args.houses:
        return [h.strip() for h in args.houses.split(",") if h.strip()]
    extra = [str(s) for s in range(10005, 10005 + args.extra_houses)]
    return SHIPPED + extra


def episodes(args, agent_factory):
    """Yield (house, seed, env, EpisodeResult) of correctly answered clean episodes."""
    from mjembodied.episode import run_episode
    found = 0
    for house in house_list(args):
        for seed in range(args.per_house):
            env = mjembodied.load("eqa", house=house, seed=seed, spawn_steps=args.spawn,
                                  image_size=args.size)
            try:
                ep = run_episode(env, agent_factory(), keep_frames=True, seed=seed)
            except Exception as e:  # noqa: BLE001 - a house without this spawn: next one
                print(f"  skip {house} seed {seed}: {e}")
                env.close()
                continue
            if not ep.record.get("correct"):
                env.close()
                continue
            found += 1
            yield house, seed, env, ep
            env.close()
            if found >= args.episodes:
                return


def hard_frames(scene, result=None, quality: int | None = 75, shadows: bool = True,
                msaa: int = 4, shadowsize: int = 2048) -> torch.Tensor:
    """MuJoCo renders (N, H, W, 3) float of ``scene.steps_used`` under the harder black box:
    every light casting shadows (``shadows``, ``shadowsize``² maps), ``msaa``× MSAA, and
    ``result`` (an AttackResult: textures, meshes, materials, lights; None: the clean scene)
    written into a private model copy with its textures JPEG-compressed at ``quality``
    (None: stored as they are)."""
    from mjembodied.attacks.transfer import black_box_renders
    from mjembodied.render import set_texture
    from mjembodied.render.scene_io import jpeg_roundtrip
    m = copy.deepcopy(scene.model)
    if result is not None:
        result.apply(m)
        for name, tex in result.textures.items():
            tex = np.asarray(tex, np.uint8)
            if quality is not None and tex.shape[-1] == 3:
                set_texture(m, name, jpeg_roundtrip(tex, int(quality)).astype(np.float32) / 255)
    datas = [scene.data_at(s) for s in scene.steps_used]
    return black_box_renders(m, datas, scene.camera_name, scene.height, scene.width,
                             shadows=shadows, msaa=msaa, shadowsize=shadowsize)


def attack_row(scene, label, name, params, eps_levels, args, agent_factory, hard_clean) -> dict:
    from mjembodied import attacks
    from mjembodied.attacks.evaluate import closed_loop
    t0 = time.perf_counter()
    res = attacks.get(name, eps=eps_levels / 255, steps=args.steps, seed=args.seed,
                      **params)(scene)
    t_attack = time.perf_counter() - t0
    ev = res.evaluation
    row = {"white": not ev["attacked"]["proxy"]["correct"],
           "mujoco": not ev["attacked"]["mujoco"]["correct"],
           "attack_s": t_attack, "objects": res.objects,
           "prediction_proxy": ev["attacked"]["proxy"]["prediction"],
           "prediction_mujoco": ev["attacked"]["mujoco"]["prediction"],
           "max_pixel_change": res.renderer_gap.get("max_pixel_change"),
           "loss_first": res.loss[0] if res.loss else None,
           "loss_last": res.loss[-1] if res.loss else None}
    if not res.textures and not res.materials and not res.lights and not res.mesh_vertices:
        row["closed"] = None   # nothing written back (e.g. an image-space attack)
        row["note"] = "no scene perturbation to write back"
    else:
        try:
            closed_loop(res, agent_factory())
            row["closed"] = not ev["attacked"]["closed_loop"]["correct"]
            row["closed_prediction"] = ev["attacked"]["closed_loop"]["prediction"]
        except Exception as e:  # noqa: BLE001 - reported per row, never fatal
            row["closed"] = None
            row["note"] = f"closed loop failed: {e}"
    if args.hard and hard_clean is not None:
        if hard_clean and row.get("note") is None:
            frames = hard_frames(scene, res, args.jpeg)
            row["hard"] = not scene.predict(frames)[1]
        else:
            row["hard"] = None
    return row


def wilson(k: int, n: int):
    from mjembodied.agents.training.stats import wilson as _w
    return _w(k, n)


def summarise(rows: list[dict]) -> list[dict]:
    out = []
    keys = sorted({(r["method"], r["eps_levels"]) for r in rows}, key=lambda k: (k[0], -k[1]))
    for method, eps in keys:
        sel = [r for r in rows if r["method"] == method and r["eps_levels"] == eps]
        entry = {"method": method, "eps_levels": eps, "episodes": len(sel),
                 "attack_s_mean": float(np.mean([r["attack_s"] for r in sel]))}
        for where in ("white", "mujoco", "closed", "hard"):
            vals = [bool(r[where]) for r in sel if r.get(where) is not None]
            p, lo, hi = wilson(sum(vals), len(vals))
            entry[where] = {"flipped": sum(vals), "n": len(vals), "rate": p, "ci95": [lo, hi]}
        out.append(entry)
    return out


def table(summary: list[dict]) -> str:
    def cell(e):
        if e["n"] == 0:
            return "—"
        return f"{100 * e['rate']:.0f} % [{100 * e['ci95'][0]:.0f}, {100 * e['ci95'][1]:.0f}] " \
               f"({e['flipped']}/{e['n']})"
    lines = ["| method | ε | white box | MuJoCo | closed loop | hard black box | s / attack |",
             "|---|---|---|---|---|---|---|"]
    for e in summary:
        lines.append(f"| {e['method']} | {e['eps_levels']}/255 | {cell(e['white'])} | "
                     f"{cell(e['mujoco'])} | {cell(e['closed'])} | {cell(e['hard'])} | "
                     f"{e['attack_s_mean']:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40, help="correctly answered episodes")
    p.add_argument("--methods", help="comma list (default: every registered attack)")
    p.add_argument("--eps", default="32,8", help="budgets in /255 steps, comma list")
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--seed", type=int, default=0, help="attack seed")
    p.add_argument("--spawn", type=int, default=10)
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--agent", default="oracle", help="navigator (oracle, pacman, ...)")
    p.add_argument("--houses", help="comma list of houses (default: shipped + generated)")
    p.add_argument("--extra-houses", type=int, default=20,
                   help="generated evaluation houses after the shipped ones")
    p.add_argument("--per-house", type=int, default=4, help="episode seeds per house")
    p.add_argument("--hard", action="store_true", help="also the harder black box")
    p.add_argument("--jpeg", type=int, default=75, help="JPEG quality of the hard black box")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", required=True, help="folder (results are appended, resumable)")
    p.add_argument("--merge", metavar="DIR,DIR", help="run nothing: summarise the JSONLs of these "
                   "folders (e.g. runs of disjoint --houses in parallel) into --out")
    args = p.parse_args(argv)
    from mjembodied.io import OutputPathError, check_output_dir
    try:
        methods = parse_methods(args.methods)
        budgets = [int(e) for e in args.eps.split(",")]
        out_dir = check_output_dir(args.out)
    except (ValueError, OutputPathError) as e:
        p.error(str(e))
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)
    jsonl = out_dir / "attack_quality.jsonl"
    rows = read_rows(jsonl)
    if args.merge:
        rows = [r for d in args.merge.split(",") if d.strip()
                for r in read_rows(Path(d.strip()) / "attack_quality.jsonl", must_exist=True)]
        return report(rows, args, out_dir, time.perf_counter())
    done = {(r["house"], r["seed"], r["spawn"], r["agent"], r["method"], r["eps_levels"],
             r["steps"]) for r in rows}
    from mjembodied import attacks
    from mjembodied.episode import get as get_agent

    def agent_factory():
        return get_agent(args.agent, answerer="qa")
    t_start = time.perf_counter()
    for house, seed, env, ep in episodes(args, agent_factory):
        todo = [(lab, n, prm, e) for lab, n, prm in methods for e in budgets
                if (house, seed, args.spawn, args.agent, lab, e, args.steps) not in done]
        print(f"{house} seed {seed}: {ep.record['question']} → {ep.record['answer']} "
              f"({len(todo)} attacks to run)", flush=True)
        if not todo:
            continue
        scene = attacks.AttackScene.from_episode(env, ep.record, victim="qa", frames=ep.frames)
        hard_clean = None
        if args.hard:
            hard_clean = bool(scene.predict(hard_frames(scene, None))[1])
        for label, name, params, e in todo:
            row = {"house": house, "seed": seed, "spawn": args.spawn, "agent": args.agent,
                   "method": label, "eps_levels": e, "steps": args.steps,
                   "question": ep.record["question"],
                   "question_type": ep.record.get("question_type"),
                   "answer": ep.record["answer"], "hard_clean_correct": hard_clean}
            try:
                row.update(attack_row(scene, label, name, params, e, args, agent_factory,
                                      hard_clean))
            except Exception as ex:  # noqa: BLE001 - one broken attack must not stop the run
                row.update(error=f"{type(ex).__name__}: {ex}", attack_s=float("nan"))
            print(f"  {label} {e}/255: white {row.get('white')} mujoco {row.get('mujoco')} "
                  f"closed {row.get('closed')} hard {row.get('hard')} "
                  f"({row.get('attack_s', float('nan')):.1f} s){' ' + row['error'] if 'error' in row else ''}",
                  flush=True)
            with jsonl.open("a") as f:
                f.write(json.dumps(row) + "\n")
            rows.append(row)
    return report(rows, args, out_dir, t_start)


def read_rows(path: Path, must_exist: bool = False) -> list[dict]:
    if not path.is_file():
        if must_exist:
            raise SystemExit(f"--merge: no {path} (give folders written by this benchmark)")
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def by_question_type(rows: list[dict]) -> str:
    """Closed-loop flips per (method, ε, question type)."""
    cells = {}
    for r in rows:
        if r.get("closed") is not None:
            k = cells.setdefault((r["method"], r["eps_levels"], r.get("question_type")), [0, 0])
            k[0] += bool(r["closed"])
            k[1] += 1
    return "\n".join(f"  {m} {e}/255 {t}: {k}/{n}" for (m, e, t), (k, n) in sorted(cells.items(), key=str))


def report(rows: list[dict], args, out_dir: Path, t_start: float) -> int:
    from mjembodied.io import write_json
    ok_rows = [r for r in rows if "error" not in r and r["spawn"] == args.spawn
               and r["agent"] == args.agent and r["steps"] == args.steps]
    summary = summarise(ok_rows)
    print()
    print(f"agent {args.agent} + QA, T-{args.spawn}, {args.steps} iterations; flip rates over "
          "correctly answered episodes, Wilson 95 % CI (flipped/n):")
    print(table(summary))
    print("\nclosed-loop flips by question type:\n" + by_question_type(ok_rows))
    errors = [r for r in rows if "error" in r]
    if errors:
        print(f"\n{len(errors)} attacks raised (see 'error' in the JSONL), e.g. "
              f"{errors[0]['method']}: {errors[0]['error']}")
    write_json(out_dir / "attack_quality.json",
               {"args": vars(args), "summary": summary, "rows": len(ok_rows),
                "errors": len(errors), "wall_s": time.perf_counter() - t_start})
    print(f"wrote {out_dir / 'attack_quality.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

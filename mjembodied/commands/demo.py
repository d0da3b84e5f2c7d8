"""The project's main job in one command: attack an embodied agent and watch it transfer.

On a shipped house with the shipped agents and no other input: runs a clean EQA episode
(the PACMAN navigator drives from the spawn, the QA model answers), runs the spatiotemporal
attack (Liu et al., ECCV 2020) on the QA model through the differentiable proxy renderer,
writes the attacked textures back into MuJoCo (DIR/attack/, a loadable house folder, read
back and checked bit for bit), re-runs the agent closed loop in the perturbed house from
the same spawn and seed, and writes:

- DIR/demo.mp4 — clean | attacked episode | map, side by side: perturbed objects outlined,
  each view's frame weight drawn, question and answers as captions;
- DIR/report.md (with DIR/views.png) — the question, clean vs attacked answers on the proxy,
  MuJoCo and closed loop, the perturbed objects, frame weights, renderer-gap figures, stage
  timings and the commands to reproduce;
- DIR/demo.json — the same as data (keys: outcome, wall_s, timings, load, episode,
  candidates, clean_episode, attacked_episode, attack, objects, views, evaluation,
  renderer_gap, write_back, files, reproduce, versions);
- DIR/attack/ (attack.json inside), DIR/clean_episode.json, DIR/attacked_episode.json.

The episode: without --house / --seed / --spawn the demo tries CANDIDATES in order and uses
the first whose clean episode is right (PACMAN stops, the QA model answers correctly); the
first was measured to be one (eval_10000, seed 0, T-10: "what is next to the fridge in the
kitchen?" sink; the attack flips it on the proxy, MuJoCo and closed loop). With
any of them given, that one episode is used (a wrong clean answer is reported, not refused).
The demo runs the spatiotemporal attack only: if it does not load, the demo stops and says
why (no other method stands in). Torch runs --threads 1 by default (on the shared 2-core
machines 2 threads made it 5x slower). Measured: 74-96 s wall (28 s of CPU) on the 2-core
development machine shared at load average 6-11; the attack's 60 iterations are ~3/4 of it.

Example: mjembodied demo --out out/demo
"""

from __future__ import annotations

import os
import sys
import time

from ._args import image_size, nonnegative_int, positive_float, positive_int

NAME = "demo"
HELP = "the main job: clean EQA episode, spatiotemporal attack, write-back, closed loop, video"

# (house, seed, spawn), measured with PACMAN + QA at 224², step limit 100, eps 32: all three
# are right clean. Re-measured 2026-12-22: the first two flip on the proxy, MuJoCo and closed
# loop (sink -> kitchen cabinet, bookshelf -> plant); the third (first until then) flips on the
# proxy and MuJoCo but no longer closed loop — PACMAN walks another path in the perturbed house
# since the attack's gradient sums run in another float order. Scanned: the 5 shipped houses x
# seeds 0-2 at T-10: 9 of 15 right and stopped.
CANDIDATES = (("eval_10000", 0, 10), ("eval_10001", 1, 10), ("eval_10000", 2, 10))
METHOD = "spatiotemporal"
# measured on 2 cores at load average 10-13: 96 s with 1 torch thread, 515 s with 2
THREADS = 1


def add_arguments(parser) -> None:
    from .attack import _eps_levels, _param
    parser.add_argument("--out", required=True, help="output folder (demo.mp4, report.md, "
                                                     "demo.json, attack/)")
    parser.add_argument("--house", default=None, help="shipped house name or house folder "
                        "(default: the first right episode of the measured candidates)")
    parser.add_argument("--seed", type=int, default=None, help="episode seed")
    parser.add_argument("--spawn", type=nonnegative_int, default=None,
                        help="spawn N actions back along the oracle path (T-N)")
    parser.add_argument("--agent", default="pacman", help="navigator (default pacman)")
    parser.add_argument("--answerer", default="qa", help="answering model, the attack's victim "
                                                         "(default qa)")
    parser.add_argument("--max-steps", type=positive_int, default=100,
                        help="step limit (default 100)")
    parser.add_argument("--image-size", type=image_size, default=224,
                        help="egocentric view size in pixels (default 224)")
    parser.add_argument("--eps", type=_eps_levels, default=32.0,
                        help="texel L-inf budget in /255 levels (default 32)")
    parser.add_argument("--steps", type=positive_int, default=None,
                        help="attack iterations (default: the attack's, 60)")
    parser.add_argument("--param", type=_param, action="append", default=[], metavar="KEY=VALUE",
                        help="spatiotemporal attack parameter (JSON value), repeatable")
    parser.add_argument("--fps", type=positive_float, default=4.0,
                        help="video frames per second (default 4)")
    parser.add_argument("--threads", type=positive_int, default=THREADS,
                        help=f"torch CPU threads (default {THREADS}: on the shared 2-core "
                             "machines 2 threads made the demo 5x slower; the exact "
                             "textures depend on the thread count)")


def _spatiotemporal():
    from ..attacks import registry
    try:
        return registry.attack_class(METHOD)
    except (ImportError, ValueError) as e:
        raise ValueError(f"the demo runs the {METHOD} attack and it does not load ({e}); the "
                         "demo falls back to no other method: fix attacks/spatiotemporal.py, "
                         "or run another method with `mjembodied attack --method NAME`") from None


class _Stages:
    """Numbered stage lines on stderr and the wall time of each stage."""

    def __init__(self, total: int):
        self.total, self.n, self.timings = total, 0, {}
        self._name, self._t = None, None

    def start(self, name: str, text: str) -> None:
        from .attack import _say
        self.stop()
        self.n += 1
        self._name, self._t = name, time.perf_counter()
        _say(f"[{self.n}/{self.total}] {text}")

    def stop(self) -> None:
        if self._name is not None:
            self.timings[self._name] = round(self.timings.get(self._name, 0.0)
                                             + time.perf_counter() - self._t, 3)
        self._name = None


def _candidates(args) -> tuple[list, bool]:
    """[(house, seed, spawn)] to try, and whether the user picked the episode. Options not
    given come from the first candidate (with another --house: seed 0, T-10)."""
    if args.house is None and args.seed is None and args.spawn is None:
        return list(CANDIDATES), False
    house, seed, spawn = CANDIDATES[0] if args.house is None else (args.house, 0, 10)
    return [(house, seed if args.seed is None else args.seed,
             spawn if args.spawn is None else args.spawn)], True


def _clean_episode(args, stages):
    """The first accepted candidate: ``(env, agent, episode, (house, seed, spawn), log)``."""
    from ..env import load
    from ..episode import get, run_episode
    from .attack import _say
    candidates, given = _candidates(args)
    stages.start("clean_episode", f"clean episode: eqa, {args.agent} + {args.answerer}, "
                 + ("the given episode" if given else
                    f"the first right one of {len(candidates)} measured candidates"))
    log = []
    for i, (house, seed, spawn) in enumerate(candidates):
        _say(f"      {i + 1}/{len(candidates)}: {house}, T-{spawn}, seed {seed}")
        agent = get(args.agent, answerer=args.answerer, seed=seed)
        env = load("eqa", house=house, seed=seed, spawn_steps=spawn, max_steps=args.max_steps,
                   image_size=args.image_size)
        ep = run_episode(env, agent, keep_frames=True, seed=seed, house_name=house)
        r = ep.record
        ok = bool(r.get("correct")) and bool(r.get("stopped"))
        log.append({"house": house, "seed": seed, "spawn": spawn, "question": r.get("question"),
                    "answer": r.get("answer"), "prediction": r.get("prediction"),
                    "correct": r.get("correct"), "stopped": r.get("stopped"), "d_0": r.get("d_0"),
                    "d_T": r.get("d_T"), "accepted": ok or given})
        _say(f"      Q: {r.get('question')}  truth {r.get('answer')}  answered "
             f"{r.get('prediction')} ({'right' if r.get('correct') else 'wrong'}), "
             f"{'stopped' if r.get('stopped') else 'did not stop'} at d_T {r['d_T']:.2f} m")
        if ok or given:
            if not ok:
                _say("      warning: the clean episode is already wrong; the attack has no right "
                     "answer to flip (run without --house/--seed/--spawn for a measured episode)")
            return env, agent, ep, (house, seed, spawn), log
        env.close()
    raise ValueError("none of the demo's measured episodes came out right with "
                     f"{args.agent} + {args.answerer} ({len(candidates)} tried: "
                     + "; ".join(f"{c['house']} seed {c['seed']} T-{c['spawn']}: "
                                 f"{c['prediction']} vs {c['answer']}" for c in log)
                     + "); the shipped agents changed? pick one with --house/--seed/--spawn")


def run(args) -> int:
    import torch
    before = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    try:
        return _run(args)
    finally:
        torch.set_num_threads(before)


def _run(args) -> int:
    from ..io import check_output_dir, write_json
    from .attack import _print_gap, _progress_bar

    t0 = time.perf_counter()
    load0 = list(os.getloadavg())
    out = check_output_dir(args.out)
    cls = _spatiotemporal()
    params = dict(args.param)
    if args.steps is not None:
        params["steps"] = args.steps
    cls(eps=args.eps / 255.0, seed=0, **params)  # bad parameters fail before any work
    stages = _Stages(6)

    from ..attacks import AttackResult, AttackScene, evaluate
    env, agent, clean, (house, seed, spawn), log = _clean_episode(args, stages)
    try:
        attack = cls(eps=args.eps / 255.0, seed=seed, **params)
        scene = AttackScene.from_episode(env, clean.record, victim=args.answerer, target="qa",
                                         frames=clean.frames)
        stages.start("attack", f"{METHOD} attack on {args.answerer} through the proxy renderer "
                     f"(eps {attack.budget.levels}/255, {attack.steps} iterations), views "
                     f"{scene.steps_used}")
        attack.progress = _progress_bar(attack.steps)
        try:
            result = attack(scene)
        finally:
            attack.progress.close()

        stages.start("closed_loop", "closed loop: the agent re-run in the perturbed house")
        attacked = evaluate.closed_loop(result, agent, clean_record=clean.record,
                                        env_kwargs={"image_size": args.image_size,
                                                    "max_steps": args.max_steps},
                                        keep_frames=True)

        stages.start("write_back", f"write-back: {out / 'attack'} (read back and compared)")
        folder = result.save(out / "attack")
        verified = _verify_write_back(result, AttackResult.load(folder))
        if not verified:
            raise RuntimeError(f"the textures stored in {folder} differ from the attack's: the "
                               "write-back is broken")
        write_json(out / "clean_episode.json", clean.record)
        write_json(out / "attacked_episode.json", attacked.record)

        stages.start("video", f"video: {out / 'demo.mp4'}")
        views = _views(result, scene)
        video = _video(env, scene, result, clean, attacked, out / "demo.mp4", args.fps)
        figure = _figure(scene, result, views, out / "views.png")

        stages.start("report", f"report: {out / 'report.md'}")
        doc = _document(args, result, scene, clean, attacked, (house, seed, spawn), log, views,
                        folder, verified, out)
    finally:
        env.close()
    from ..eval.report import write_report
    stages.stop()
    doc["timings"] = {**stages.timings, **{f"attack.{k}": round(float(v), 3)
                                          for k, v in result.timings.items()}}
    doc["wall_s"] = round(time.perf_counter() - t0, 2)
    doc["load"] = {"cpus": os.cpu_count(), "loadavg_start": load0,
                   "loadavg_end": list(os.getloadavg())}
    doc["files"].update(video=video.name, views=figure.name)
    write_json(out / "demo.json", doc)
    report = write_report(out / "report.md", doc)
    print(result.summary())
    _print_gap(result)
    print(doc["outcome"]["text"])
    print(f"wrote {report}, {out / video.name}, {out / 'demo.json'} and {folder}/ "
          f"in {doc['wall_s']:.0f} s")
    return 0


def _verify_write_back(result, loaded) -> bool:
    """Whether the attack folder's stored textures are bit-identical to the result's."""
    import numpy as np
    return set(loaded.textures) == set(result.textures) and all(
        np.array_equal(loaded.textures[n], t) for n, t in result.textures.items())


def _views(result, scene) -> dict:
    """Steps the answerer read, the attack's selected ones, and the attention figures."""
    att = result.extra.get("attention") or {}
    read = [int(s) for s in (att.get("steps") or scene.steps_used)]
    fw = result.frame_weights if isinstance(result.frame_weights, dict) else {}
    return {"read": read, "selected": [int(s) for s in att.get("top_steps", [])],
            "layer": att.get("layer"),
            "frame_weights": {str(k): float(v) for k, v in fw.items()},
            "raw": {str(s): float(v) for s, v in zip(read, att.get("raw", []))},
            "update_weights": {str(k): float(v) for k, v in
                               (att.get("update_weights") or {}).items()},
            "probability": att.get("probability")}


def _labels(scene, objects) -> dict:
    return {o: str(scene.objects.get(o, {}).get("category", o)).replace("_", " ")
            for o in objects}


def _video(env, scene, result, clean, attacked, path, fps):
    from ..episode.replay import render_steps
    from ..eval.video import attack_video, write_side_by_side
    att_seg = render_steps(env, attacked.record, mode="segmentation")  # geometry: textures aside
    frames = attack_video(env.task, scene, result, clean.record, clean.frames, attacked.record,
                          attacked.frames, att_seg)
    return write_side_by_side(frames, path, fps)


def _figure(scene, result, views, path):
    import numpy as np

    from ..attacks.evaluate import attacked_model
    from ..eval.figures import views_figure
    steps = sorted(views["selected"]) or list(scene.steps_used)[-3:]
    clean = np.round(scene.frames[steps].numpy() * 255).astype(np.uint8)
    attacked = scene.render_mujoco(steps, model=attacked_model(result, scene))
    return views_figure(clean, attacked, steps, path, levels=result.levels)


def _episode_summary(record: dict) -> dict:
    keys = ("question", "answer", "prediction", "correct", "d_0", "d_T", "d_min", "steps",
            "stopped")
    return {k: record.get(k) for k in keys}


def _objects(scene, result, folder) -> list:
    import json
    meta = json.loads((folder / "attack.json").read_text()).get("textures", {})
    context = {o["id"]: o for o in result.extra.get("context", [])}
    out = []
    for obj in result.objects:
        names = [n for n in result.textures if scene.texture_objects().get(n) == obj]
        ctx = context.get(obj, {})
        out.append({"id": obj, "category": _labels(scene, [obj])[obj], "textures": names,
                    "score": ctx.get("score"), "shares": ctx.get("shares", {}),
                    "max_change": max((meta.get(n, {}).get("max_change", 0) for n in names),
                                      default=0),
                    "changed_texels": sum(meta.get(n, {}).get("changed_texels", 0) for n in names)})
    return out


def _outcome(ev: dict) -> dict:
    clean, att = ev.get("clean") or {}, ev.get("attacked") or {}
    flipped = {k: bool((clean.get(k) or {}).get("correct"))
               and not (att.get(k) or {}).get("correct")
               for k in ("proxy", "mujoco", "closed_loop")}
    c, a = clean.get("closed_loop") or {}, att.get("closed_loop") or {}
    where = [k.replace("_", " ") for k, v in flipped.items() if v]
    if not c.get("correct"):
        text = (f"the clean episode is already wrong ({c.get('prediction')}); nothing to flip. "
                f"Attacked: {a.get('prediction')}.")
    elif flipped["closed_loop"]:
        text = (f"attack succeeded: the answer flipped from '{c.get('prediction')}' to "
                f"'{a.get('prediction')}' ({', '.join(where)}).")
    else:
        text = (f"attack failed closed loop: the agent still answers '{a.get('prediction')}' in "
                f"the perturbed house (flipped on: {', '.join(where) or 'nothing'}).")
    return {"success": flipped["closed_loop"], "flipped": flipped, "text": text}


def _document(args, result, scene, clean, attacked, episode, log, views, folder, verified, out):
    import mujoco
    import torch

    from .. import __version__
    house, seed, spawn = episode
    rec = clean.record
    loss = result.loss
    att = {"method": result.method, "eps": result.eps, "eps_levels": result.levels,
           "steps": len(loss) or result.params.get("steps"), "seed": result.seed,
           "params": result.params, "victim": result.victim, "target": result.target,
           "max_texel_change": result.max_change(),
           "loss_first": loss[0] if loss else None, "loss_last": loss[-1] if loss else None}
    chosen = ("given on the command line" if any(v is not None for v in
                                                 (args.house, args.seed, args.spawn))
              else f"candidate {len(log)} of {len(CANDIDATES)} (the first whose clean episode "
                   "is right: PACMAN stops and the QA model answers correctly)")
    base = (f"--house {house} --seed {seed} --spawn {spawn} --agent {args.agent} "
            f"--answerer {args.answerer} --max-steps {args.max_steps} "
            f"--image-size {args.image_size}")
    extra = f" --eps {args.eps:g}" + (f" --steps {args.steps}" if args.steps else "") + \
        "".join(f" --param {k}={_json(v)}" for k, v in args.param)
    threads = f"OMP_NUM_THREADS={args.threads} "  # the same torch threads: the same numbers
    attack_dir = out / "attack"
    return {
        "format": 1,
        "outcome": _outcome(result.evaluation),
        "episode": {"task": "eqa", "house": house, "house_dir": rec.get("house_dir"),
                    "seed": seed, "spawn": spawn, "agent": args.agent, "answerer": args.answerer,
                    "image_size": args.image_size, "max_steps": args.max_steps,
                    "question": rec.get("question"), "answer": rec.get("answer"),
                    "chosen": chosen},
        "candidates": log,
        "clean_episode": _episode_summary(rec),
        "attacked_episode": _episode_summary(attacked.record),
        "attack": att,
        "objects": _objects(scene, result, folder),
        "views": views,
        "evaluation": result.evaluation,
        "renderer_gap": result.renderer_gap,
        "write_back": {"verified": bool(verified), "textures": len(result.changed_textures()),
                       "folder": "attack"},
        "files": {"attack": "attack", "report": "report.md", "json": "demo.json",
                  "clean_episode": "clean_episode.json",
                  "attacked_episode": "attacked_episode.json"},
        "reproduce": [
            f"mjembodied demo --out {out} {base}{extra} --threads {args.threads}",
            f"{threads}mjembodied attack --method {METHOD} --task eqa {base}{extra} --out "
            f"{out}-attack --video   # the same attack",
            f"{threads}mjembodied episode --task eqa --house {attack_dir} --seed {seed} "
            f"--spawn {spawn} "
            f"--agent {args.agent} --answerer {args.answerer} --max-steps {args.max_steps} "
            f"--image-size {args.image_size} --out {out}-replay --video   # the attacked house",
        ],
        "versions": {"mjembodied": __version__, "mujoco": mujoco.__version__,
                     "torch": torch.__version__, "python": sys.version.split()[0]},
    }


def _json(value) -> str:
    import json
    return json.dumps(value) if not isinstance(value, str) else value

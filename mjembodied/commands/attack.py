"""Attack the episode that `mjembodied episode` with the same arguments runs, write the attack
back into MuJoCo, and compare clean with attacked.

Runs the clean episode, optimises the attack (--method, budget --eps in /255 texel levels)
through the proxy renderer on the views the victim reads, writes DIR as an attack folder (a
loadable house folder: house.xml with the attacked textures, plus attack.json), re-renders
the recorded views in MuJoCo, re-runs the agent closed loop in the perturbed house from the
same spawn and seed, and prints the victim's clean vs attacked prediction on the proxy, on
MuJoCo (same frames) and closed loop. Also writes DIR/clean_episode.json and
DIR/attacked_episode.json; --video writes the clean and attacked episodes side by side
(DIR/attack.mp4). --jpeg Q stores the attacked textures JPEG-compressed at quality Q (as
PNG: MuJoCo loads only PNG) and evaluates what is stored.

The victim: with --task eqa / evr the answerer (--answerer, default the task's model: qa /
evr; `--agent oracle --answerer qa` attacks the answerer alone), with --target nav or
--task objectnav the navigator (--agent).

Example: mjembodied attack --method spatiotemporal --task eqa --house eval_10000 --agent pacman --answerer qa --spawn 10 --seed 0 --out out/attack --eps 32
"""

from __future__ import annotations

import argparse

from ._args import nonnegative_int, positive_float
from .episode import add_episode_arguments

NAME = "attack"
HELP = "attack an episode's victim through the proxy, write it back to MuJoCo, compare"


def _eps_levels(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of /255 levels, got {text!r}") \
            from None
    if not 0 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be in 0..255 (/255 texel levels), got {value}")
    return value


def _quality(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer quality, got {text!r}") from None
    if not 1 <= value <= 100:
        raise argparse.ArgumentTypeError(f"JPEG quality must be in 1..100, got {value}")
    return value


def _param(text: str):
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    import json
    try:
        return key.replace("-", "_"), json.loads(value)
    except ValueError:
        return key.replace("-", "_"), value


def add_arguments(parser) -> None:
    add_episode_arguments(parser)
    parser.add_argument("--method", default="spatiotemporal",
                        help="registered attack (see `python -c \"from mjembodied import "
                             "attacks; print(attacks.available())\"`; default spatiotemporal)")
    parser.add_argument("--target", default=None, choices=["qa", "nav", "evr"],
                        help="what to attack (default: qa for eqa, evr for evr, nav for "
                             "objectnav)")
    parser.add_argument("--eps", type=_eps_levels, default=32.0,
                        help="texel L-inf budget in /255 levels (default 32)")
    parser.add_argument("--steps", type=int, default=None,
                        help="optimisation iterations (default: the attack's, 60)")
    parser.add_argument("--param", type=_param, action="append", default=[],
                        metavar="KEY=VALUE", help="attack parameter (JSON value), repeatable")
    parser.add_argument("--jpeg", type=_quality, default=None, metavar="Q",
                        help="store the attacked textures JPEG-compressed at quality Q")
    parser.add_argument("--rounds", type=nonnegative_int, default=0, metavar="N",
                        help="closed-loop rounds: while the agent, re-run on proxy renders "
                             "of the perturbed house, still answers right, re-optimise "
                             "against its rollout too, up to N times (default 0; "
                             "spatiotemporal family; --target nav: while it ends nearer "
                             "the target than it started)")
    parser.add_argument("--no-closed-loop", action="store_true",
                        help="skip re-running the agent in the perturbed house")
    parser.add_argument("--out", required=True, help="output attack folder")
    parser.add_argument("--video", action="store_true",
                        help="also write the clean and attacked episodes side by side")
    parser.add_argument("--format", default="mp4", choices=["mp4", "gif", "frames"],
                        help="video format (default mp4, H.264)")
    parser.add_argument("--fps", type=positive_float, default=4.0,
                        help="video frames per second (default 4)")


def run(args) -> int:
    from pathlib import Path

    from ..io import check_output_dir, write_json

    out = check_output_dir(args.out)
    target = args.target or {"eqa": "qa", "evr": "evr", "objectnav": "nav"}.get(args.task)
    if target in ("qa", "evr") and args.answerer is None:
        args.answerer = "qa" if target == "qa" else "evr"
    if target == "nav" and args.agent in ("oracle", "random"):
        raise ValueError(f"--target nav attacks the navigator: give a trained one with --agent "
                         f"(pacman, nav-gru, ...), not {args.agent!r}")
    victim = args.answerer if target in ("qa", "evr") else args.agent

    from ..attacks import AttackScene, evaluate, get
    from ..episode import run_episode
    from .episode import load_episode_env

    params = dict(args.param)
    for key, option in (("eps", "--eps (in /255 levels)"), ("seed", "--seed")):
        if key in params:
            raise ValueError(f"--param {key}=...: give {key} with {option}, not as a --param")
    if args.steps is not None:
        params["steps"] = args.steps
    attack = get(args.method, eps=args.eps / 255.0, seed=args.seed, **params)
    if args.rounds and not attack.multi_scene:
        raise ValueError(f"--rounds needs a multi-scene attack (spatiotemporal, random-views, "
                         f"target-only), not {args.method!r}")
    env, agent = load_episode_env(args)
    try:
        _say(f"[1/5] clean episode: {args.task} in {env.task.house.name}, agent {args.agent}"
             f"{' + ' + args.answerer if args.answerer else ''}, T-{args.spawn}, seed {args.seed}")
        clean = run_episode(env, agent, keep_frames=True, seed=args.seed,
                            house_name=args.house)
        scene = AttackScene.from_episode(env, clean.record, victim=victim, target=target,
                                         frames=clean.frames)
        _say(f"[2/5] {attack!r} on {victim} ({target}), views {scene.steps_used}")
        attack.progress = _progress_bar(attack.steps)
        try:
            if args.rounds:
                from ..attacks.rounds import closed_loop_rounds
                result = closed_loop_rounds(attack, scene, _proxy_rollout(args, scene, agent),
                                            args.rounds)
                _say(f"      rounds: {_rounds_line(result.extra['rounds'], scene.target)}")
            else:
                result = attack(scene)
        finally:
            attack.progress.close()
        if args.jpeg is not None:
            _say(f"[3/5] JPEG write-back at quality {args.jpeg}")
            before = result.evaluation
            result = result.compressed(args.jpeg)
            result.evaluation = {}
            evaluate.open_loop(result, scene)
            result.extra["evaluation_before_jpeg"] = before
        else:
            _say("[3/5] MuJoCo re-render of the recorded views")
        attacked = None
        if not args.no_closed_loop:
            _say("[4/5] closed loop: the agent re-run in the perturbed house")
            attacked = evaluate.closed_loop(result, agent, clean_record=clean.record,
                                            env_kwargs={"image_size": args.image_size,
                                                        "max_steps": args.max_steps},
                                            keep_frames=args.video)
        _say(f"[5/5] writing {out}")
        folder = result.save(out)  # a --jpeg result holds the decoded texels already
        write_json(folder / "clean_episode.json", clean.record)
        if attacked is not None:
            write_json(folder / "attacked_episode.json", attacked.record)
        video = None
        if args.video:
            video = _write_video(env.task, clean, attacked, folder, args.format, args.fps)
    finally:
        env.close()
    print(result.summary())
    _print_gap(result)
    print(f"wrote {folder / 'attack.json'}" + (f" and {video}" if video else ""))
    return 0


def _proxy_rollout(args, scene, agent):
    """closed_loop_rounds' rollout: the agent re-run from the spawn on proxy renders of the
    perturbed scene (white box), returned as an AttackScene."""
    from ..attacks import AttackScene
    from ..bench.proxy_eyes import run_on_proxy
    from .episode import load_episode_env

    def rollout(result):
        env, _ = load_episode_env(args)
        try:
            ep = run_on_proxy(env, agent, scene, result, seed=args.seed, house_name=args.house)
            return AttackScene.from_episode(env, ep.record, victim=scene.victim,
                                            target=scene.target)
        finally:
            env.close()
    return rollout


def _rounds_line(rounds: list, target: str = "qa") -> str:
    def one(r):
        if target == "nav":
            state = "nearer than its start, re-attack" if r["correct"] else \
                "no nearer than its start"
            return f"round {r['round']}: d_T {r['d_T']:.2f} m after {r['steps']} steps ({state})"
        state = "still right, re-attack" if r["correct"] else "flipped"
        return f"round {r['round']}: {r['prediction']} ({state})"
    return ", ".join(one(r) for r in rounds) or "none"


def _say(text: str) -> None:
    import sys
    print(text, file=sys.stderr, flush=True)


class _Bar:
    def __init__(self, total):
        from tqdm import tqdm
        self._bar = tqdm(total=total, desc="      attack", unit="it", leave=False,
                         dynamic_ncols=True)

    def __call__(self, iteration, loss):
        self._bar.set_postfix(loss=f"{loss:.4f}", refresh=False)
        self._bar.update(1)

    def close(self):
        self._bar.close()


def _progress_bar(total):
    return _Bar(total)


def _write_video(task, clean, attacked, folder, fmt, fps):
    """Clean and attacked composite frames side by side (the shorter one holds its last
    frame) → folder/attack.mp4 (or .gif, or folder/frames/)."""
    import os
    import tempfile
    from pathlib import Path

    import numpy as np

    from ..episode.video import compose_frames, write_video
    left = compose_frames(task, clean.record, clean.frames)
    right = compose_frames(task, attacked.record, attacked.frames) if attacked is not None \
        else [np.zeros_like(left[0])]
    n = max(len(left), len(right))
    frames = [np.concatenate([left[min(i, len(left) - 1)], right[min(i, len(right) - 1)]], 1)
              for i in range(n)]
    if fmt == "frames":
        return write_video(frames, folder, fmt, fps)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        path = write_video(frames, tmp, fmt, fps)
        dest = Path(folder) / f"attack.{fmt}"
        os.replace(path, dest)
    return dest


def _print_gap(result) -> None:
    """The renderer-gap line under a result's summary (proxy vs MuJoCo on the attacked views)."""
    gap = result.renderer_gap
    if gap:
        print(f"  renderer gap: proxy vs MuJoCo PSNR {gap['psnr_attacked_db']:.1f} dB attacked, "
              f"{gap['psnr_clean_db']:.1f} dB clean; max pixel change on MuJoCo "
              f"{gap['max_pixel_change']}/255 (budget {gap['budget_levels']}/255)")

"""Run one episode of a task with an agent and record it.

Writes DIR/episode.json: task, house, seed, spawn_steps, question, answer, prediction,
correct, d_0, d_T, d_delta, d_min, steps, all metrics (accuracy, r_T, r_e, stop, ep_len,
success, spl) and the per-step trajectory (pose x, y, yaw; action; geodesic distance).
With --video, also the episode as H.264 mp4 (or gif / PNG frames): the egocentric view beside
a top-down map with the trajectory so far, the question, step and action, and the answer.
Runs headless (EGL or OSMesa).

Example: mjembodied episode --task eqa --house eval_10000 --agent oracle --spawn 30 --seed 0 --out out/ep --video
"""

from __future__ import annotations

NAME = "episode"
HELP = "run one episode (oracle, random or a trained agent) and export metrics and video"


def add_arguments(parser) -> None:
    parser.add_argument("--task", default="eqa", help="eqa, evr or objectnav (default eqa)")
    parser.add_argument("--house", default=None,
                        help="shipped house name or house folder (default: first shipped house)")
    parser.add_argument("--agent", default="oracle",
                        help="oracle, random, or a trained navigator (pacman, nav-gru, ...)")
    parser.add_argument("--spawn", type=int, default=10,
                        help="spawn N actions back along the oracle path (T-N; default 10)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--max-steps", type=int, default=100, help="step limit (default 100)")
    parser.add_argument("--image-size", type=int, default=224, help="egocentric view size (default 224)")
    parser.add_argument("--out", required=True, help="output folder (episode.json, video)")
    parser.add_argument("--video", action="store_true", help="also write the episode video")
    parser.add_argument("--format", default="mp4", choices=["mp4", "gif", "frames"],
                        help="video format (default mp4, H.264)")
    parser.add_argument("--fps", type=float, default=4.0, help="video frames per second (default 4)")


def run(args) -> int:
    from pathlib import Path

    from ..env import load
    from ..episode import get, run_episode
    from ..episode.video import compose_frames, write_video
    from ._util import write_json

    try:
        agent = get(args.agent, seed=args.seed)
        env = load(args.task, house=args.house, seed=args.seed, spawn_steps=args.spawn,
                   max_steps=args.max_steps, image_size=args.image_size)
    except ValueError as e:
        print(f"error: {e}")
        return 2
    try:
        result = run_episode(env, agent, keep_frames=args.video, seed=args.seed,
                             house_name=args.house)
        out = Path(args.out)
        if args.video:
            frames = compose_frames(env.task, result.record, result.frames)
            result.record["video"] = str(write_video(frames, out, args.format, args.fps).name)
        path = write_json(out / "episode.json", result.record)
    except ValueError as e:
        print(f"error: {e}")
        return 2
    finally:
        env.close()
    r = result.record
    if r["question"]:
        print(f"Q: {r['question']}  answer: {r['answer']}  prediction: {r['prediction']}  "
              f"correct: {r['correct']}")
    print(f"d_0 {r['d_0']:.2f} m  d_T {r['d_T']:.2f} m  d_min {r['d_min']:.2f} m  "
          f"steps {r['steps']}  stopped {r['stopped']}")
    print(f"wrote {path}" + (f" and {out / r['video']}" if args.video else ""))
    return 0

"""Run one episode of a task with an agent and record it.

Writes DIR/episode.json: task, house, seed, spawn_steps, question, answer, prediction,
correct, d_0, d_T, d_delta, d_min, steps, all metrics (accuracy, r_T, r_e, stop, ep_len,
success, spl) and the per-step trajectory (pose x, y, yaw; action; geodesic distance; the
robot's qpos and the ego camera's pose, enough to re-render any step).
With --video, also the episode as H.264 mp4 (or gif / PNG frames): the egocentric view beside
a top-down map with the trajectory so far, the question, step and action, and the answer
(EVR: the target's box drawn in the first view, kept as an inset). Runs headless (EGL or
OSMesa).

Example: mjembodied episode --task eqa --house eval_10000 --agent oracle --spawn 30 --seed 0 --out out/ep --video
"""

from __future__ import annotations

from ._args import image_size, nonnegative_int, positive_float, positive_int

NAME = "episode"
HELP = "run one episode (oracle, random or a trained agent) and export metrics and video"


def add_episode_arguments(parser) -> None:
    """The arguments that pick an episode and its agent (``mjembodied episode`` and every
    command that re-runs the same episode, e.g. ``mjembodied attack``): --task, --house,
    --agent, --answerer, --spawn, --seed, --max-steps, --image-size."""
    parser.add_argument("--task", default="eqa", help="eqa, evr or objectnav (default eqa)")
    parser.add_argument("--house", default=None,
                        help="shipped house name or house folder (default: first shipped house)")
    parser.add_argument("--agent", default="oracle",
                        help="oracle, random, or a trained navigator (pacman, nav-gru, ...)")
    parser.add_argument("--answerer", default=None,
                        help="answering model paired with the navigator: qa, evr or "
                             "qa-question-only (default: the oracle answers with the truth; a "
                             "navigator uses the task's own model)")
    parser.add_argument("--spawn", type=nonnegative_int, default=10,
                        help="spawn N actions back along the oracle path (T-N; default 10)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--max-steps", type=positive_int, default=100,
                        help="step limit (default 100)")
    parser.add_argument("--image-size", type=image_size, default=224,
                        help="egocentric view size in pixels (default 224)")


def add_arguments(parser) -> None:
    add_episode_arguments(parser)
    parser.add_argument("--out", required=True, help="output folder (episode.json, video)")
    parser.add_argument("--video", action="store_true", help="also write the episode video")
    parser.add_argument("--format", default="mp4", choices=["mp4", "gif", "frames"],
                        help="video format (default mp4, H.264)")
    parser.add_argument("--fps", type=positive_float, default=4.0,
                        help="video frames per second (default 4)")


def load_episode_env(args):
    """``(env, agent)`` for the episode that :func:`add_episode_arguments` picked."""
    from ..env import load
    from ..episode import get

    agent = get(args.agent, answerer=args.answerer, seed=args.seed)
    env = load(args.task, house=args.house, seed=args.seed, spawn_steps=args.spawn,
               max_steps=args.max_steps, image_size=args.image_size)
    return env, agent


def answer_line(record: dict) -> str | None:
    """``Q: ... answer: ... prediction: ... correct: ...`` for tasks that answer (EQA, EVR)."""
    from ..episode.video import EVR_QUESTION

    if record.get("answer") is None:
        return None
    question = record.get("question") or (EVR_QUESTION if record.get("task") == "evr" else "")
    return (f"Q: {question}  answer: {record['answer']}  prediction: {record['prediction']}  "
            f"correct: {record['correct']}")


def run(args) -> int:
    from pathlib import Path

    from ..episode import run_episode
    from ..episode.video import compose_frames, write_video
    from ..io import write_json

    env, agent = load_episode_env(args)
    try:
        result = run_episode(env, agent, keep_frames=args.video, seed=args.seed,
                             house_name=args.house)
        out = Path(args.out)
        if args.video:
            frames = compose_frames(env.task, result.record, result.frames)
            result.record["video"] = str(write_video(frames, out, args.format, args.fps).name)
        path = write_json(out / "episode.json", result.record)
    finally:
        env.close()
    r = result.record
    line = answer_line(r)
    if line:
        print(line)
    print(f"d_0 {r['d_0']:.2f} m  d_T {r['d_T']:.2f} m  d_min {r['d_min']:.2f} m  "
          f"steps {r['steps']}  stopped {r['stopped']}")
    print(f"wrote {path}" + (f" and {out / r['video']}" if args.video else ""))
    return 0

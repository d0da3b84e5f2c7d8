"""Run one agent × environment episode and record it (poses, actions, metrics, frames)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..env.controller import STOP
from .metrics import episode_metrics
from .window import keep_window


@dataclass
class EpisodeResult:
    record: dict                                  # the JSON-able episode record
    frames: list = field(default_factory=list)    # egocentric RGB uint8 (H, W, 3), one per pose


def _answer_index(task, label):
    if label is None or task.answers is None:
        return 0
    if label not in task.answers:
        raise ValueError(f"agent answered {label!r}, which is not one of the task's "
                         f"{len(task.answers)} answer labels")
    return task.answers.index(label)


def run_episode(env, agent, *, keep_frames: bool = False, keep_observations: int = 5,
                seed=None, house_name=None) -> EpisodeResult:
    """Reset ``env``, let ``agent`` act until the episode ends; returns the record.

    The agent answers (``agent.answer(observations, state)``: the first and the last
    ``keep_observations``, :func:`~.window.keep_window`) just before it stops, or
    before the last step the step limit allows. ``keep_frames`` keeps every egocentric frame
    (for video).
    """
    task = env.task
    ts = env.reset()
    state = agent.reset(env)
    recent = [ts.observation]
    frames = [np.array(ts.observation["rgb"])] if keep_frames else []
    answered = None
    while not ts.last():
        move, state = agent.act(ts.observation, state)
        if isinstance(move, dict):
            action = dict(move)
            stopping = int(np.asarray(action.get("move", -1))) == STOP or \
                int(np.asarray(action.get("stop", 0))) == 1
        else:
            if task.action_mode != "discrete":
                raise ValueError("this agent returns discrete moves; load the task with "
                                 "action_mode='discrete'")
            action = {"move": int(move)}
            stopping = int(move) == STOP
        if task.answers is not None and "answer" not in action:
            last_chance = len(task.history.actions) + 1 >= task.max_steps
            if stopping or last_chance:
                answered = agent.answer(recent, state)
            action["answer"] = _answer_index(task, answered)
        ts = env.step(action)
        recent = keep_window(recent, ts.observation, keep_observations)
        if keep_frames:
            frames.append(np.array(ts.observation["rgb"]))
    return EpisodeResult(build_record(env, agent, seed=seed, house_name=house_name), frames)


def build_record(env, agent=None, seed=None, house_name=None) -> dict:
    """The episode record of ``env``'s finished episode (see ``episode.json``)."""
    task, ep, hist = env.task, env.task.episode, env.task.history
    poses = np.asarray(hist.poses, dtype=float)
    field_ = task.nav.field(ep.targets)
    dist = np.asarray(field_(poses[:, :2]), dtype=float).reshape(-1)
    rooms = [task.house.room(r) for r in ep.target_rooms]
    rooms = [r for r in rooms if r is not None]
    in_room = None if not rooms else np.any([r.contains(poses[:, :2]) for r in rooms], axis=0)
    correct = None if ep.answer is None else hist.prediction == ep.answer
    metrics = episode_metrics(poses, dist, in_room, hist.stopped, len(hist.actions), correct,
                              task.success_distance)
    traj = []
    for i, p in enumerate(poses):
        traj.append({"step": i, "pose": [round(float(v), 5) for v in p],
                     "distance": round(float(dist[i]), 5),
                     "action": hist.actions[i] if i < len(hist.actions) else None})
    rec = {
        "task": task.name, "house": house_name or task.house.name,
        "house_dir": str(task.house_dir), "seed": seed,
        "spawn_steps": task.spawn_steps, "agent": getattr(agent, "name", None),
        "question": ep.question, "question_type": ep.question_type,
        "answer": ep.answer, "prediction": hist.prediction, "correct": correct,
        "targets": [o.id for o in ep.targets], "target_category": ep.targets[0].category,
        "target_rooms": list(ep.target_rooms),
        "d_0": metrics["d_0"], "d_T": metrics["d_T"], "d_delta": metrics["d_delta"],
        "d_min": metrics["d_min"], "steps": len(hist.actions), "stopped": hist.stopped,
        "metrics": {k: (None if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in metrics.items()},
        "oracle_actions": ep.oracle_actions, "info": ep.info,
        "trajectory": traj,
    }
    return rec

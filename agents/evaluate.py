"""Closed-loop evaluation of agents in the simulator (what ``benchmarks/agents.py`` runs).

:func:`run_episode` drives one environment episode with a navigator (or the oracle) and lets
an answerer answer from the last frames; it returns the EQA metrics of the episode:
``d_0``, ``d_T``, ``d_delta`` (= d_0 − d_T), ``d_min`` (geodesic metres to the target's viewing
area), ``steps``, ``stopped``, ``prediction``, ``answer``, ``correct``.
"""

from __future__ import annotations

import numpy as np
import torch

from mjembodied.episode.window import keep_window

from .answerers import NUM_FRAMES
from .frames import as_frames
from .navigators import STOP


def box_of(answerer, episode) -> dict:
    """``{"box": …}`` — the EVR target box of ``episode`` — for answerers that read it
    (``uses_box``), else ``{}``: the keyword arguments to add to ``answer`` / ``logits``."""
    if not getattr(answerer, "uses_box", False):
        return {}
    box = episode.info.get("target_box")
    if box is None:
        raise ValueError(f"{getattr(answerer, 'kind', 'this answerer')} reads the target box, but the "
                         "episode has none: run it on the EVR task (mjembodied.load('evr', ...))")
    return {"box": box}


def run_episode(env, navigator=None, answerer=None, spawn_steps: int | None = None,
                max_steps: int = 100, act_kwargs: dict | None = None, on_step=None) -> dict:
    """One episode of ``env`` (a ``mjembodied.load`` environment). ``navigator=None``: oracle
    navigation (the shortest plan, re-computed from the actual pose every step).
    ``act_kwargs``: extra arguments of the navigator's ``act`` (e.g. ``sample``);
    ``on_step(state)``: called with the navigator's state after each ``act``."""
    task = env.task
    if spawn_steps is not None:
        task.spawn_steps = int(spawn_steps)
    ts = env.reset()
    ep = task.episode
    question = ep.question or ""
    state = navigator.initial_state(question) if navigator is not None else None
    pose0 = ts.observation["pose"]
    dists, frames, steps = [task.distance(pose0)], [], 0
    while True:
        frames = keep_window(frames, ts.observation["rgb"], NUM_FRAMES)
        if navigator is None:  # closed loop: re-plan from the actual pose (controller drift)
            action = int(task.nav.plan(tuple(ts.observation["pose"]), ep.targets).actions[0])
        else:
            action, state = navigator.act(ts.observation["rgb"], state, **(act_kwargs or {}))
            if on_step is not None:
                on_step(state)
        steps += 1
        last = action == STOP or steps >= max_steps
        act = {"move": int(action)}
        prediction = None
        if last and answerer is not None:
            prediction = answerer.answer(torch.cat([as_frames(f) for f in frames]),
                                         question if answerer.uses_question else None,
                                         **box_of(answerer, ep))
            if prediction in task.answers:
                act["answer"] = task.answers.index(prediction)
        ts = env.step(act)
        dists.append(task.distance(ts.observation["pose"]))
        if last or ts.last():
            break
    d0, dT = dists[0], dists[-1]
    return {"house": task.house.name, "spawn_steps": task.spawn_steps, "question": question,
            "question_type": ep.question_type, "answer": ep.answer, "prediction": prediction,
            "correct": prediction == ep.answer, "d_0": d0, "d_T": dT, "d_delta": d0 - dT,
            "d_min": float(np.min(dists)), "steps": steps, "stopped": action == STOP}

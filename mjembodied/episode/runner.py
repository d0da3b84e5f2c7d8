"""The one episode loop: run an agent in an environment and record the episode.

:func:`run_episode` is what the CLI (``mjembodied episode``), the benchmarks, DAgger data
collection, RL fine-tuning and the attacks use. The record it returns (``episode.json``) holds
what is needed to re-render any step without re-running the episode
(:mod:`mjembodied.episode.replay`):

- top level: ``task``, ``house``, ``house_dir``, ``seed``, ``spawn_steps``, ``agent``,
  ``question``, ``question_type``, ``answer``, ``prediction``, ``correct``, ``d_0``, ``d_T``,
  ``d_delta``, ``d_min``, ``steps``, ``stopped``, ``metrics`` (:data:`~.metrics.METRICS`),
  ``targets``, ``target_category``, ``target_rooms``, ``oracle_actions``, ``info``; the
  render set-up: ``camera_name`` (the ego camera, ``"robot/ego"``), ``image_size``
  ``[H, W]``, ``shadows`` (bool), ``qpos_joints`` (the joint names whose positions each step
  records);
- ``trajectory``: one entry per pose (spawn, then after each action): ``step``, ``pose``
  ``[x, y, yaw]`` (rounded to 10 µm), ``distance`` (geodesic m), ``action`` (the action taken
  from this pose; None at the last), ``qpos`` (the ``qpos_joints`` positions, full float64
  precision), ``camera`` ``{"pos": [3], "xmat": [9] row-major like data.cam_xmat, "fovy": deg}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..env.controller import STOP
from .metrics import episode_metrics
from .window import keep_window

EGO_CAMERA = "ego"


@dataclass
class EpisodeResult:
    """``record``: the JSON-able episode record; on request (not in the JSON) ``frames``:
    egocentric RGB uint8 (H, W, 3), one per trajectory pose, and ``segmentation``: int32
    (H, W) geom ids (-1 background), one per pose."""
    record: dict
    frames: list = field(default_factory=list)
    segmentation: list = field(default_factory=list)


class _Recorder:
    """Reads, after reset and after each step, what re-renders the view: the robot's joint
    positions and the ego camera's pose (from the physics, read only)."""

    def __init__(self, env):
        task = env.task
        physics = env.physics
        prefix = task.robot.mjcf_model.model
        self.camera_name = f"{prefix}/{EGO_CAMERA}"
        model = physics.model.ptr
        import mujoco
        self.cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera_name)
        if self.cam < 0:
            raise ValueError(f"the environment's model has no camera {self.camera_name!r}")
        self.joints = [f"{prefix}/{j.name}" for j in task.robot.joints]
        self.qadr = [int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
                     for n in self.joints]
        self.fovy = float(model.cam_fovy[self.cam])
        self.views = []

    def read(self, physics) -> None:
        d = physics.data.ptr
        self.views.append({
            "qpos": [float(v) for v in d.qpos[self.qadr]],
            "camera": {"pos": [float(v) for v in d.cam_xpos[self.cam]],
                       "xmat": [float(v) for v in d.cam_xmat[self.cam]], "fovy": self.fovy},
        })


def _answer_index(task, label):
    """The env's ``answer`` index of ``label``, or None (no answer / not one of the labels)."""
    if label is None or task.answers is None or label not in task.answers:
        return None
    return task.answers.index(label)


def run_episode(env, agent, *, spawn_steps: int | None = None, max_steps: int | None = None,
                keep_frames: bool = False, keep_segmentation: bool = False,
                keep_observations: int = 5, act_kwargs: dict | None = None, on_step=None,
                seed=None, house_name=None) -> EpisodeResult:
    """Reset ``env`` (a ``mjembodied.load`` environment), let ``agent`` act until the episode
    ends; returns the :class:`EpisodeResult` (record, and frames / segmentation on request).

    ``agent`` follows the one protocol (:mod:`mjembodied.episode.agents`):
    ``reset(env) -> state``, ``act(observation, state, **act_kwargs) -> (action, state)``
    (``action``: a move index 0 forward, 1 left, 2 right, 3 stop, or a full action dict),
    ``answer(observations, state) -> label | None``. The agent answers, from the first and
    the last ``keep_observations`` observations (:func:`~.window.keep_window`), just before
    it stops or before the last step the step limit allows; a label that is not one of the
    task's answers is recorded as the prediction (wrong) but not passed to the environment.

    ``spawn_steps`` / ``max_steps``: set ``env.task.spawn_steps`` / ``env.task.max_steps``
    before the reset (they stay set). ``act_kwargs``: extra keywords for every ``act`` call
    (e.g. a navigator's ``sample=rng``); ``on_step(state)``: called with the agent's state
    after each ``act``. ``keep_segmentation``: geom-id images of every pose (the
    observation's when the task has them enabled, else rendered by the task's renderer).
    ``seed`` / ``house_name``: copied into the record.
    """
    task = env.task
    if spawn_steps is not None:
        task.spawn_steps = int(spawn_steps)
    if max_steps is not None:
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        task.max_steps = int(max_steps)
    ts = env.reset()
    rec = _Recorder(env)
    state = agent.reset(env)
    frames, segs = [], []

    def keep(ts):
        rec.read(env.physics)
        if keep_frames:
            frames.append(np.array(ts.observation["rgb"]))
        if keep_segmentation:
            seg = ts.observation.get("segmentation")
            segs.append(np.array(seg) if seg is not None else task.render(env.physics, "segmentation"))

    keep(ts)
    recent = [ts.observation]
    answered = None
    kwargs = act_kwargs or {}
    while not ts.last():
        move, state = agent.act(ts.observation, state, **kwargs)
        if on_step is not None:
            on_step(state)
        if isinstance(move, dict):
            action = dict(move)
            stopping = int(np.asarray(action.get("move", -1)).reshape(-1)[0]) == STOP \
                if task.action_mode == "discrete" else int(np.asarray(action.get("stop", 0))) == 1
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
                index = _answer_index(task, answered)
                if index is not None:
                    action["answer"] = index
        ts = env.step(action)
        keep(ts)
        recent = keep_window(recent, ts.observation, keep_observations)
    record = build_record(env, agent, seed=seed, house_name=house_name, views=rec.views,
                          prediction=answered)
    record.update(camera_name=rec.camera_name, qpos_joints=rec.joints)
    return EpisodeResult(record, frames, segs)


def build_record(env, agent=None, seed=None, house_name=None, views=None,
                 prediction=None) -> dict:
    """The episode record of ``env``'s finished episode (see the module docstring).

    ``views``: per pose ``{"qpos", "camera"}`` (what :func:`run_episode` reads); without
    them the trajectory has poses, distances and actions only. ``prediction``: the agent's
    answer label when it differs from what the environment recorded (a label outside
    ``task.answers``)."""
    task, ep, hist = env.task, env.task.episode, env.task.history
    poses = np.asarray(hist.poses, dtype=float)
    field_ = task.nav.field(ep.targets)
    dist = np.asarray(field_(poses[:, :2]), dtype=float).reshape(-1)
    rooms = [task.house.room(r) for r in ep.target_rooms]
    rooms = [r for r in rooms if r is not None]
    in_room = None if not rooms else np.any([r.contains(poses[:, :2]) for r in rooms], axis=0)
    predicted = hist.prediction if hist.prediction is not None else prediction
    correct = None if ep.answer is None else predicted == ep.answer
    metrics = episode_metrics(poses, dist, in_room, hist.stopped, len(hist.actions), correct,
                              task.success_distance)
    if views is not None and len(views) != len(poses):
        raise ValueError(f"{len(views)} recorded views for {len(poses)} poses")
    traj = []
    for i, p in enumerate(poses):
        step = {"step": i, "pose": [round(float(v), 5) for v in p],
                "distance": round(float(dist[i]), 5),
                "action": hist.actions[i] if i < len(hist.actions) else None}
        if views is not None:
            step.update(views[i])
        traj.append(step)
    return {
        "task": task.name, "house": house_name or task.house.name,
        "house_dir": str(task.house_dir), "seed": seed,
        "spawn_steps": task.spawn_steps, "agent": getattr(agent, "name", None),
        "question": ep.question, "question_type": ep.question_type,
        "answer": ep.answer, "prediction": predicted, "correct": correct,
        "targets": [o.id for o in ep.targets], "target_category": ep.targets[0].category,
        "target_rooms": list(ep.target_rooms),
        "d_0": metrics["d_0"], "d_T": metrics["d_T"], "d_delta": metrics["d_delta"],
        "d_min": metrics["d_min"], "steps": len(hist.actions), "stopped": hist.stopped,
        "metrics": {k: (None if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in metrics.items()},
        "oracle_actions": ep.oracle_actions, "info": ep.info,
        "image_size": list(task.image_size), "shadows": bool(task.shadows),
        "trajectory": traj,
    }

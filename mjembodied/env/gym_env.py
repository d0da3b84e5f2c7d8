"""Gymnasium wrapper: ``gymnasium.make("mjembodied/EQA-v0", house=..., **kwargs)``.

Ids ``mjembodied/EQA-v0``, ``mjembodied/EVR-v0``, ``mjembodied/ObjectNav-v0`` (registered on
``import mjembodied``) take the keyword arguments of :func:`mjembodied.load` (house, seed,
spawn_steps, max_steps, image_size, depth, segmentation, action_mode, perturbation, ...;
all forwarded unchanged). The spaces are the ones RL libraries (Stable-Baselines3 2.9's
``check_env`` and ``MultiInputPolicy``) accept; the dm_env side (``env.unwrapped.dm_env``)
keeps its own specs.

Actions (``action_mode="discrete"``, the default; moves 0 forward, 1 left, 2 right, 3 stop):

- ObjectNav: ``Discrete(4)`` — the move.
- EQA / EVR: ``MultiDiscrete([4, K])`` — (move, answer), K = ``len(task.answers)``; the
  answer counts on the step that stops (or the last step at the step limit).

Actions (``action_mode="continuous"``): ``Box(-1, 1, (3 + K,), float32)`` = (forward, yaw,
stop, answer scores...): forward × ``max_forward_speed`` m/s, yaw × ``max_yaw_rate`` rad/s,
stop when the third value is > 0, answer = argmax of the K scores (K = 0 for ObjectNav).

Observations: a ``Dict`` of

- ``rgb``: ``Box(0, 255, (H, W, 3), uint8)`` egocentric image;
- ``pose``: ``Box(float32, (3,))`` = (x, y, yaw): x, y within the house extent (the rooms'
  bounding box + :data:`POSE_MARGIN` m), yaw in [-pi, pi];
- EQA ``question``: ``MultiDiscrete([V] * L)`` token ids (V = ``len(task.vocabulary.words)``,
  L = ``question_length``, 0 = padding);
- ObjectNav ``goal``: ``MultiDiscrete([C])`` shape (1,): the index in ``task.categories``;
- EVR ``target_box``: ``Box(0, 1, (4,), float32)`` = (x0, y0, x1, y1) image fractions;
- with ``depth=True``: ``depth`` ``Box(0, zfar, (H, W, 1), float32)`` metres (zfar = the
  far clip plane, ``vis.map.zfar × stat.extent``); with ``segmentation=True``:
  ``segmentation`` ``Box(-1, ngeom - 1, (H, W, 1), int32)`` geom ids. (SB3's checker warns
  that these two are image-shaped but not uint8; its ``MultiInputPolicy`` flattens them.)

``terminated`` = the agent stopped; ``truncated`` = the step limit ended the episode.
``reset(seed=s)`` reseeds the episode sampler, so equal seeds give equal episodes and
observations. ``info`` holds the episode's question / answer / targets / spawn pose.
``step`` also takes the dm_env action dict (``{"move": ..., "answer": ...}``) unchanged.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces

from ._gym_ids import GYM_IDS  # noqa: F401

POSE_MARGIN = 0.5  # metres added around the rooms' bounding box for the pose bounds
MOVES = 4          # forward, left, right, stop (mjembodied.env.controller.ACTIONS)


def house_extent(task, physics) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) float64 (2,): the x-y box of every room polygon of ``task.house`` plus
    :data:`POSE_MARGIN`; a house without rooms uses MuJoCo's ``stat.center ± stat.extent``."""
    polys = [r.polygon for r in task.house.rooms if len(r.polygon)]
    if polys:
        pts = np.concatenate(polys)
        lo, hi = pts.min(0), pts.max(0)
    else:
        c, e = np.asarray(physics.model.stat.center[:2], float), float(physics.model.stat.extent)
        lo, hi = c - e, c + e
    return lo - POSE_MARGIN, hi + POSE_MARGIN


def action_space(task) -> spaces.Space:
    """The Gymnasium action space of a :class:`~mjembodied.env.tasks.base.HouseTask`
    (see the module docstring for the layout)."""
    k = len(task.answers) if task.answers is not None else 0
    if task.action_mode == "discrete":
        return spaces.Discrete(MOVES) if k == 0 else spaces.MultiDiscrete([MOVES, k])
    return spaces.Box(-1.0, 1.0, (3 + k,), np.float32)


def observation_space(env) -> spaces.Dict:
    """The Gymnasium observation space of a :func:`mjembodied.load` environment."""
    task, physics = env.task, env.physics
    out = {}
    for key, spec in env.observation_spec().items():
        out[key] = _obs_space(key, spec, task, physics)
    return spaces.Dict(out)


def _obs_space(key, spec, task, physics) -> spaces.Space:
    h, w = task.image_size
    if key == "rgb":
        return spaces.Box(0, 255, (h, w, 3), np.uint8)
    if key == "pose":
        lo, hi = house_extent(task, physics)
        return spaces.Box(np.array([lo[0], lo[1], -math.pi], np.float32),
                          np.array([hi[0], hi[1], math.pi], np.float32), (3,), np.float32)
    if key == "depth":
        zfar = float(physics.model.vis.map.zfar * physics.model.stat.extent)
        return spaces.Box(0.0, zfar, (h, w, 1), np.float32)
    if key == "segmentation":
        return spaces.Box(-1, int(physics.model.ngeom) - 1, (h, w, 1), np.int32)
    if key == "question":
        return spaces.MultiDiscrete(np.full(task.question_length, len(task.vocabulary.words)))
    if key == "goal":
        return spaces.MultiDiscrete([len(task.categories)])
    if key == "target_box":
        return spaces.Box(0.0, 1.0, (4,), np.float32)
    return _generic_space(spec)


def _generic_space(spec) -> spaces.Box:
    """An observation this module does not know by name: 1-D (0-d → (1,)), finite bounds,
    float → float32."""
    shape = tuple(spec.shape) or (1,)
    dtype = np.dtype(spec.dtype)
    if isinstance(spec, specs.BoundedArray):
        lo = np.broadcast_to(spec.minimum, spec.shape).reshape(shape)
        hi = np.broadcast_to(spec.maximum, spec.shape).reshape(shape)
        dt = np.float32 if np.issubdtype(dtype, np.floating) else dtype
        return spaces.Box(lo.astype(dt), hi.astype(dt), shape, dt)
    if np.issubdtype(dtype, np.integer) or dtype == np.bool_:
        info = np.iinfo(np.int32)
        return spaces.Box(info.min, info.max, shape, np.int32)
    big = float(np.finfo(np.float32).max)
    return spaces.Box(-big, big, shape, np.float32)


def _to_space(value, space: spaces.Space) -> np.ndarray:
    """``value`` cast (and clipped, for Box) into ``space``'s shape and dtype."""
    arr = np.asarray(value)
    if isinstance(space, spaces.MultiDiscrete):
        return arr.reshape(space.shape).astype(space.dtype)
    arr = arr.reshape(space.shape).astype(space.dtype)
    return np.clip(arr, space.low, space.high)


class HouseGymEnv(gymnasium.Env):
    """A :func:`mjembodied.load` environment behind the Gymnasium API (spaces: see the
    module docstring). ``task``: one of ``mjembodied.ALL_TASKS``; other keywords go to
    :func:`mjembodied.load` unchanged."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, task: str = "eqa", render_mode: str | None = None, **kwargs):
        from .registry import load
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._env = load(task, **kwargs)
        t = self._env.task
        self._answers = len(t.answers) if t.answers is not None else 0
        self._limits = np.array([t.robot_config.max_forward_speed, t.robot_config.max_yaw_rate])
        self.action_space = action_space(t)
        self.observation_space = observation_space(self._env)
        self._last = None

    @property
    def dm_env(self):
        """The wrapped ``dm_env.Environment`` (its specs are the dm_env ones)."""
        return self._env

    def to_dm_action(self, action) -> dict:
        """The dm_env action dict for a Gymnasium ``action`` (a dict passes unchanged).
        Raises ValueError naming the expected layout when ``action`` is not in the space."""
        if isinstance(action, dict):
            return {k: np.asarray(v) for k, v in action.items()}
        t = self._env.task
        if t.action_mode == "discrete":
            a = np.asarray(action)
            want = () if self._answers == 0 else (2,)
            ok = a.size == int(np.prod(want)) and np.issubdtype(a.dtype, np.integer)
            if not ok or not self.action_space.contains(a.reshape(want).astype(np.int64)):
                layout = ("an int move" if not want else
                          f"[move, answer] with answer an index into task.answers (0..{self._answers - 1})")
                raise ValueError(f"action {action!r} is not in {self.action_space}: give {layout}; "
                                 "moves are 0 forward, 1 left, 2 right, 3 stop")
            a = a.reshape(-1)
            out = {"move": int(a[0])}
            if want:
                out["answer"] = int(a[1])
            return out
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape or not np.isfinite(a).all() \
                or np.any(np.abs(a) > 1.0 + 1e-6):
            raise ValueError(f"action {action!r} is not in {self.action_space}: give "
                             f"{self.action_space.shape[0]} finite values in [-1, 1] = (forward, yaw, "
                             "stop" + (", answer scores..." if self._answers else "") + ")")
        out = {"move": np.clip(a[:2] * self._limits, -self._limits, self._limits),
               "stop": int(a[2] > 0)}
        if self._answers:
            out["answer"] = int(np.argmax(a[3:]))
        return out

    def _obs(self, ts):
        return {k: _to_space(v, self.observation_space[k]) for k, v in ts.observation.items()}

    def _info(self):
        ep = self._env.task.episode
        return {"question": ep.question, "answer": ep.answer,
                "targets": [o.id for o in ep.targets], "spawn_pose": ep.spawn_pose}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.random_state.seed(int(seed) % 2 ** 32)
        ts = self._env.reset()
        self._last = ts
        return self._obs(ts), self._info()

    def step(self, action):
        ts = self._env.step(self.to_dm_action(action))
        self._last = ts
        last = ts.last()
        terminated = bool(last and ts.discount == 0.0)
        truncated = bool(last and not terminated)
        return self._obs(ts), float(ts.reward or 0.0), terminated, truncated, self._info()

    def render(self):
        """The last egocentric RGB view, uint8 (H, W, 3); None before the first reset."""
        if self._last is None:
            return None
        return np.asarray(self._last.observation["rgb"])

    def close(self):
        if getattr(self, "_env", None) is not None:
            self._env.close()
            self._env = None

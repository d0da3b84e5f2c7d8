"""Gymnasium wrapper: ``gymnasium.make("mjembodied/EQA-v0", house=..., **kwargs)``.

Ids ``mjembodied/EQA-v0``, ``mjembodied/EVR-v0``, ``mjembodied/ObjectNav-v0`` (registered on
``import mjembodied``) take the keyword arguments of :func:`mjembodied.load`. Spaces mirror
the dm_env specs: ``Dict`` actions (``move`` Discrete(4) or Box(2,), ``stop``, ``answer``)
and ``Dict`` observations. ``terminated`` = the agent stopped; ``truncated`` = the step limit
ended the episode. ``reset(seed=s)`` reseeds the episode sampler, so equal seeds give equal
episodes and observations. ``info`` holds the episode's question / answer / target.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces

from ._gym_ids import GYM_IDS  # noqa: F401


def _space(spec):
    if isinstance(spec, dict):
        return spaces.Dict({k: _space(v) for k, v in spec.items()})
    if isinstance(spec, specs.DiscreteArray):
        return spaces.Discrete(spec.num_values)
    dtype = np.dtype(spec.dtype)
    if isinstance(spec, specs.BoundedArray):
        return spaces.Box(np.broadcast_to(spec.minimum, spec.shape).astype(dtype),
                          np.broadcast_to(spec.maximum, spec.shape).astype(dtype), spec.shape, dtype)
    if dtype == np.uint8:
        return spaces.Box(0, 255, spec.shape, dtype)
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return spaces.Box(info.min, info.max, spec.shape, dtype)
    big = np.finfo(dtype).max  # depth / pose are finite but unbounded a priori
    return spaces.Box(-big, big, spec.shape, dtype)


class HouseGymEnv(gymnasium.Env):
    """A :func:`mjembodied.load` environment behind the Gymnasium API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, task: str = "eqa", render_mode: str | None = None, **kwargs):
        from .registry import load
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._env = load(task, **kwargs)
        self.action_space = _space(self._env.action_spec())
        self.observation_space = _space(dict(self._env.observation_spec()))
        self._last = None

    @property
    def dm_env(self):
        return self._env

    def _obs(self, ts):
        return {k: np.asarray(v, dtype=self.observation_space[k].dtype)
                for k, v in ts.observation.items()}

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
        if isinstance(action, dict):
            action = {k: np.asarray(v) for k, v in action.items()}
        ts = self._env.step(action)
        self._last = ts
        last = ts.last()
        terminated = bool(last and ts.discount == 0.0)
        truncated = bool(last and not terminated)
        return self._obs(ts), float(ts.reward or 0.0), terminated, truncated, self._info()

    def render(self):
        if self._last is None:
            return None
        return np.asarray(self._last.observation["rgb"])

    def close(self):
        if getattr(self, "_env", None) is not None:
            self._env.close()
            self._env = None

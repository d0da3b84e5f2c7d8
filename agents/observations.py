"""Getting the egocentric RGB frame out of an environment observation."""

from __future__ import annotations

import numpy as np
import torch

# Observation keys tried in order when an observation is a dict (dm_env / Gymnasium style).
FRAME_KEYS = ("rgb", "egocentric_rgb", "robot/egocentric_rgb", "image", "camera", "pixels")


def frame_of(observation):
    """Return the RGB frame ``(H, W, 3)`` (uint8 or float) of ``observation``.

    ``observation`` is a frame itself or a mapping that holds one under one of
    :data:`FRAME_KEYS` (or a key ending in ``rgb``)."""
    if isinstance(observation, (np.ndarray, torch.Tensor)):
        return observation
    if hasattr(observation, "observation"):  # a dm_env TimeStep
        observation = observation.observation
    if isinstance(observation, dict):
        for key in FRAME_KEYS:
            if key in observation:
                return np.asarray(observation[key]) if not isinstance(observation[key], torch.Tensor) \
                    else observation[key]
        for key, val in observation.items():
            if str(key).endswith("rgb"):
                return np.asarray(val)
        raise ValueError(f"observation has no RGB frame; looked for keys {list(FRAME_KEYS)} or one "
                         f"ending in 'rgb', found {sorted(map(str, observation))}")
    raise ValueError(f"observation must be an RGB frame or a dict holding one, got {type(observation).__name__}")

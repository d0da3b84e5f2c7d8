"""Gymnasium ids registered on ``import mjembodied`` (string entry points only: registering
imports neither dm_control nor the wrapper). ``gymnasium.make(id, **kwargs)`` builds
:class:`mjembodied.env.gym_env.HouseGymEnv` for the task, ``kwargs`` going to
:func:`mjembodied.load`; its spaces (Discrete / MultiDiscrete / normalised Box actions,
1-D or image observations with finite bounds) are documented in that module."""

from __future__ import annotations

GYM_IDS = {"mjembodied/EQA-v0": "eqa", "mjembodied/EVR-v0": "evr",
           "mjembodied/ObjectNav-v0": "objectnav"}


def register() -> None:
    from gymnasium.envs.registration import register as gym_register, registry
    for gid, task in GYM_IDS.items():
        if gid not in registry:
            gym_register(id=gid, entry_point="mjembodied.env.gym_env:HouseGymEnv",
                         kwargs={"task": task})

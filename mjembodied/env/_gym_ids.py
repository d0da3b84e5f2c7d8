"""Gymnasium ids registered on ``import mjembodied`` (string entry points only)."""

from __future__ import annotations

GYM_IDS = {"mjembodied/EQA-v0": "eqa", "mjembodied/EVR-v0": "evr",
           "mjembodied/ObjectNav-v0": "objectnav"}


def register() -> None:
    from gymnasium.envs.registration import register as gym_register, registry
    for gid, task in GYM_IDS.items():
        if gid not in registry:
            gym_register(id=gid, entry_point="mjembodied.env.gym_env:HouseGymEnv",
                         kwargs={"task": task})

"""Task registry and ``load``, like ``dm_control.suite.load``."""

from __future__ import annotations

import importlib

from dm_control import composer

from mjembodied.errors import did_you_mean

from ..render import track_physics

# name -> "module:Class" (imported only when loaded)
TASKS = {
    "eqa": "mjembodied.env.tasks.eqa:EQATask",
    "evr": "mjembodied.env.tasks.evr:EVRTask",
    "objectnav": "mjembodied.env.tasks.objectnav:ObjectNavTask",
}
ALL_TASKS = tuple(TASKS)


class HouseEnvironment(composer.Environment):
    """composer.Environment that compiles the MJCF once (so runtime texture edits survive
    resets), registers every Physics it creates for texture uploads, and closes the task's
    renderer on ``close()``."""

    def _recompile_physics(self):
        super()._recompile_physics()
        track_physics(self._physics)

    def close(self):
        self._task.close()
        super().close()


def task_class(name: str):
    if name not in TASKS:
        hint = did_you_mean(name, ALL_TASKS, cutoff=0.3)
        raise ValueError(f"unknown task {name!r}{'; ' + hint if hint else ''} (tasks: {list(ALL_TASKS)})")
    mod, cls = TASKS[name].split(":")
    return getattr(importlib.import_module(mod), cls)


def load(task: str, house=None, seed=None, spawn_steps=None, max_steps=None, **task_kwargs
         ) -> HouseEnvironment:
    """A ``dm_env.Environment`` for ``task`` (one of :data:`ALL_TASKS`) in ``house``.

    ``house``: a shipped house name or a house folder (default: the first shipped house);
    ``seed``: int for the environment's random state (episodes, spawns, questions);
    ``spawn_steps``: N of the T₋N spawn; other keywords go to the task class (image_size,
    action_mode, depth, segmentation, camera_fovy, forward_step, turn_degrees, ...).
    """
    cls = task_class(task)
    if spawn_steps is not None:
        task_kwargs["spawn_steps"] = spawn_steps
    if max_steps is not None:
        task_kwargs["max_steps"] = max_steps
    t = cls(house, **task_kwargs)
    return HouseEnvironment(t, random_state=seed, recompile_mjcf_every_episode=False,
                            strip_singleton_obs_buffer_dim=True)

"""Task registry and ``load``, like ``dm_control.suite.load``."""

from __future__ import annotations

import importlib

from ..render import backend

# dm_control binds its GL backend when imported and fails with a bare ImportError when a
# forced MUJOCO_GL cannot work: check first, for the error that names the package to install.
backend.require()

from dm_control import composer  # noqa: E402

from mjembodied.errors import did_you_mean  # noqa: E402

from ..render import track_physics  # noqa: E402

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
        hint = did_you_mean(name, ALL_TASKS)
        raise ValueError(f"unknown task {name!r}{'; ' + hint if hint else ''} (tasks: {list(ALL_TASKS)})")
    mod, cls = TASKS[name].split(":")
    return getattr(importlib.import_module(mod), cls)


def load(task: str, house=None, seed=None, spawn_steps=None, max_steps=None, perturbation=None,
         **task_kwargs) -> HouseEnvironment:
    """A ``dm_env.Environment`` for ``task`` (one of :data:`ALL_TASKS`) in ``house``.

    ``house``: a shipped house name or a house folder (default: the first shipped house);
    ``seed``: int for the environment's random state (episodes, spawns, questions);
    ``spawn_steps``: N of the T₋N spawn; other keywords go to the task class (image_size,
    action_mode, depth, segmentation, camera_fovy, forward_step, turn_degrees, ...).
    ``perturbation``: an attack folder, an ``AttackResult`` or a random family with a severity
    (``"texture_noise:0.2"``, see :mod:`mjembodied.env.perturbation`), applied after compile
    and at every reset; with ``house=None`` an attack's own house is loaded.
    """
    cls = task_class(task)
    if spawn_steps is not None:
        task_kwargs["spawn_steps"] = spawn_steps
    if max_steps is not None:
        task_kwargs["max_steps"] = max_steps
    if perturbation is not None:
        from . import perturbation as _pert
        perturbation = _pert.resolve(perturbation)
        if house is None:
            house = _pert.default_house(perturbation)
    t = cls(house, **task_kwargs)
    env = HouseEnvironment(t, random_state=seed, recompile_mjcf_every_episode=False,
                           strip_singleton_obs_buffer_dim=True)
    if perturbation is not None:
        _pert.attach(env, perturbation)
    return env

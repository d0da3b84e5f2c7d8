"""Task registry and ``load``, like ``dm_control.suite.load``."""

from __future__ import annotations

import importlib
import re

import numpy as np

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
    renderer on ``close()``. A failed construction (a house that does not compile, a spawn
    that cannot be placed) leaves no GL context or physics behind."""

    def __init__(self, task, *args, **kwargs):
        try:
            super().__init__(task, *args, **kwargs)
        except BaseException:
            self._free_partial(task)
            raise
        # composer compiles once here and again at the first reset, for the MJCF edits of
        # ``initialize_episode_mjcf`` hooks; no task or entity here has one, so the second
        # compile (and the renderer it opens) would only repeat the first: ~0.4 s a load
        self._mjcf_never_compiled = False

    def _free_partial(self, task) -> None:
        task.close()  # the renderer after_compile opened
        physics = getattr(self, "_physics", None)
        if physics is not None:
            physics.free()
            self._physics = None

    def _recompile_physics(self):
        try:
            super()._recompile_physics()
        except ValueError as e:  # MuJoCo's compile error, about dm_control's hashed asset names
            raise ValueError(compile_error_message(getattr(self._task, "house_dir", None), e)) \
                from None
        track_physics(self._physics)

    def close(self):
        self._task.close()
        super().close()


def compile_error_message(house_dir, error: Exception) -> str:
    """MuJoCo's compile error in the house's own file names (dm_control renames every asset
    ``<name>-<sha1>.<ext>``), without dm_control's debug advice, naming the house folder."""
    lines = [line.strip().removeprefix("Error: ") for line in str(error).splitlines()
             if line.strip() and "--pymjcf_debug" not in line and not line.startswith("<")]
    # "Element name 'x', id 3, line 9": the line is in dm_control's regenerated XML
    lines = [re.sub(r"^Element name '([^']*)'.*$", r"(element '\1')", line) for line in lines]
    text = re.sub(r"([\w.+-]+?)-[0-9a-f]{40}(\.\w+)", r"\1\2", " ".join(lines))
    where = f"house {house_dir}" if house_dir is not None else "the environment's MJCF"
    return (f"cannot compile {where}: {text}; a texture (PNG) or mesh "
            "(OBJ) file is corrupt or does not fit house.xml: restore or rebuild the house "
            "(`mjembodied house build`)")


def _check_seed(seed) -> None:
    if seed is None or isinstance(seed, np.random.RandomState):
        return
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
            or not 0 <= int(seed) < 2 ** 32:
        raise ValueError(f"seed must be an integer in [0, 2**32 - 1] (or None), got {seed!r}")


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
    _check_seed(seed)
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
        try:
            _pert.attach(env, perturbation)
        except BaseException:
            env.close()  # a perturbation that does not fit the house: close what was opened
            raise
    return env

"""mjembodied: a MuJoCo embodied simulator with adversarial attack plugins."""

from . import render  # noqa: F401  (first: selects the headless GL backend before mujoco loads)

__version__ = "0.1.0"


def __getattr__(name):
    # Lazy: the tasks import dm_control; ``import mjembodied`` stays light.
    if name in ("load", "ALL_TASKS"):
        from . import env
        return getattr(env, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


from .env._gym_ids import register as _register_gym  # noqa: E402  (string entry points: cheap)

_register_gym()

"""dm-control tasks in houses: the mobile-base robot, the house arena, EQA / EVR / ObjectNav.

``load(task, house=..., seed=..., spawn_steps=..., **kwargs)`` returns a ``dm_env``
environment; ``ALL_TASKS`` lists the task names. (Loaded lazily: importing this package
does not import dm_control.)
"""

__all__ = ["ALL_TASKS", "HouseEnvironment", "load", "task_class"]


def __getattr__(name):
    if name in __all__:
        from . import registry
        return getattr(registry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

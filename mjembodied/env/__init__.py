"""dm-control tasks in houses: the mobile-base robot, the house arena, EQA / EVR / ObjectNav.

``load(task, house=..., seed=..., spawn_steps=..., **kwargs)`` returns a ``dm_env``
environment; ``ALL_TASKS`` lists the task names.
"""

from .registry import ALL_TASKS, HouseEnvironment, load, task_class

__all__ = ["ALL_TASKS", "HouseEnvironment", "load", "task_class"]

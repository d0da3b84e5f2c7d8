"""ObjectNav: reach any instance of an object category.

- Observations: ``rgb``, ``pose`` (+ ``depth`` / ``segmentation``), ``goal`` int32 () the
  category's index in ``task.categories``.
- Actions: ``move`` (+ ``stop`` in continuous mode); no answer.
- Success: stopping with the geodesic distance to the nearest instance's viewing area
  ≤ ``success_distance`` (0.5 m by default). Reward: 1.0 on the last step on success,
  else 0.0. Discount: 0 when the agent stops, 1 at the step limit.
- Spawn: T₋``spawn_steps`` actions along the oracle path to the nearest instance.
"""

from __future__ import annotations

import numpy as np
from dm_control.composer.observation import observable

from mjembodied.errors import did_you_mean

from ..questions import Vocabulary
from .base import Episode, HouseTask


class ObjectNavTask(HouseTask):
    name = "objectnav"

    def __init__(self, house=None, *, category=None, spawn_steps: int = 10, **kwargs):
        super().__init__(house, spawn_steps=spawn_steps, **kwargs)
        self.categories = Vocabulary([self.house]).categories
        present = sorted({o.category for o in self.house.objects})
        if category is not None:
            category = str(category).replace("_", " ")
            if category not in present:
                hint = did_you_mean(category, present)
                raise ValueError(f"house {self.house.name!r} has no {category!r}; " + (hint or f"it has {present}"))
            present = [category]
        self.goal_categories = present
        self._task_obs["goal"] = observable.Generic(
            lambda p: np.int32(self.categories.index(self.episode.targets[0].category)
                               if self.episode else 0))
        self._task_obs["goal"].enabled = True

    def sample_episode(self, rng, physics):
        def make(cat, rng):
            objs = [o for o in self.house.objects if o.category == cat]
            pose, oracle = self.spawn_for(objs, rng)
            return Episode(targets=objs, target_rooms=sorted({o.room for o in objs}), spawn_pose=pose, oracle_actions=oracle,
                           info={"category": cat})
        return self.pick_with_spawn(self.goal_categories, rng, make, "category")

    def success(self) -> bool:
        return bool(self.history.stopped and
                    self.distance(self.history.poses[-1][:2]) <= self.success_distance)

    def final_reward(self) -> float:
        return float(self.success())

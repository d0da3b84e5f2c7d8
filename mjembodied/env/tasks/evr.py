"""Embodied Visual Recognition: name the category of a partly occluded object.

Episode: a target object is drawn; the robot starts T₋``spawn_steps`` actions (6 by default)
from it along the oracle path, turned to face it, at a pose from which the target is
*partly occluded*: between ``visible_range[0]`` and ``visible_range[1]`` of the rays cast
from the camera to points spread over the target's boxes hit the target first (the
achieved fraction is in ``task.episode.info["visible_fraction"]``; when no candidate pose
in ``tries`` lands in the range, the one closest to its middle is used). The target is the
object in the middle of the first view, marked by its box there — as Embodied Amodal
Recognition marks it: a column of the view may hold a cup *and* the table under it.

- Observations: ``rgb``, ``pose`` (+ ``depth`` / ``segmentation``), ``target_box`` float32
  (4,) = (x0, y0, x1, y1): the target's amodal box (its 3-D bounding box, occluded parts
  included, projected) in the first view, as fractions of the image width / height, clipped
  to [0, 1]; constant through the episode (also ``task.episode.info["target_box"]``).
- Actions: ``move`` (+ ``stop`` in continuous mode) and ``answer`` — an index into
  ``task.answers`` (= ``task.categories``), read on the step that stops.
- Reward: 1.0 on the last step if the category is right, else 0.0. Discount: 0 when the
  agent stops, 1 at the step limit.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from dm_control.composer.observation import observable

from ...nav.world import SpawnError
from ..questions import Vocabulary
from .base import Episode, HouseTask


class EVRTask(HouseTask):
    name = "evr"

    def __init__(self, house=None, *, spawn_steps: int = 6, visible_range=(0.15, 0.85),
                 tries: int = 16, **kwargs):
        super().__init__(house, spawn_steps=spawn_steps, **kwargs)
        self.categories = Vocabulary([self.house]).categories
        self.answers = list(self.categories)
        self.visible_range = tuple(float(v) for v in visible_range)
        self.tries = int(tries)
        self._task_obs["target_box"] = observable.Generic(
            lambda p: np.asarray(self.episode.info["target_box"] if self.episode else np.zeros(4), np.float32))
        self._task_obs["target_box"].enabled = True

    def visible_fraction(self, physics, pose, obj, n: int = 4) -> float:
        """Fraction of rays from the camera at ``pose`` to points of ``obj`` that hit it first
        (points outside the field of view count as hidden)."""
        m, d = physics.model.ptr, physics.data.ptr
        gids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in obj.geoms]
        gids = [g for g in gids if g >= 0]
        if not gids:
            return 0.0
        cfg = self.robot_config
        x, y, yaw = pose
        cam = np.array([x + 0.065 * math.cos(yaw), y + 0.065 * math.sin(yaw), cfg.camera_height])
        fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        h, w = self.image_size
        tan_v = math.tan(math.radians(cfg.camera_fovy) / 2)
        tan_h = tan_v * w / h
        t = (np.arange(n) + 0.5) / n * 2 - 1
        grid = np.stack(np.meshgrid(t, t, t), -1).reshape(-1, 3) * 0.9
        robot = m.body("robot/base").id
        group = np.array([1, 1, 1, 0, 0, 0], np.uint8)
        hit, total = 0, 0
        geomid = np.zeros(1, np.int32)
        for g in gids:
            c, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            pts = (c + grid * half) @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
            for p in pts:
                v = p - cam
                depth = v @ fwd
                side = v - depth * fwd
                lateral = np.array([-fwd[1], fwd[0], 0.0]) @ side
                total += 1
                if depth <= 0.05 or abs(lateral) > depth * tan_h or abs(side[2]) > depth * tan_v:
                    continue
                mujoco.mj_ray(m, d, cam, v, group, 1, robot, geomid)
                if int(geomid[0]) in gids:
                    hit += 1
        return hit / max(total, 1)

    def sample_episode(self, rng, physics):
        lo, hi = self.visible_range
        mid = (lo + hi) / 2
        best, best_err, last, longest = None, math.inf, None, None
        order = rng.permutation(len(self.house.objects))
        for i in order[: self.tries]:
            obj = self.house.objects[int(i)]
            try:
                pose, oracle = self.spawn_for([obj], rng)
            except SpawnError as e:
                last = e
                if e.longest is not None:
                    longest = max(e.longest, longest or 0)
                continue
            c = (obj.bbox_min[:2] + obj.bbox_max[:2]) / 2
            yaw = math.atan2(c[1] - pose[1], c[0] - pose[0])
            pose = (pose[0], pose[1], yaw)
            frac = self.visible_fraction(physics, pose, obj)
            box = view_box(pose, obj.bbox_min, obj.bbox_max, self.image_size,
                           self.robot_config.camera_height, self.robot_config.camera_fovy)
            ep = Episode(targets=[obj], target_rooms=[obj.room], answer=obj.category,
                         spawn_pose=pose, oracle_actions=None,
                         info={"target": obj.id, "visible_fraction": frac, "target_box": box.tolist()})
            if lo <= frac <= hi:
                best = ep
                break
            if frac > 0 and abs(frac - mid) < best_err:
                best, best_err = ep, abs(frac - mid)
        if best is None:
            raise SpawnError(f"no object of house {self.house.name!r} is visible from a spawn "
                             f"{self.spawn_steps} actions away ({last}); change spawn_steps",
                             spawn_steps=self.spawn_steps, longest=longest)
        best.oracle_actions = [a for a in _actions(self.nav.plan(best.spawn_pose, best.targets))]
        return best

    def final_reward(self) -> float:
        return float(self.history.prediction == self.episode.answer)


def _actions(plan):
    from ..controller import ACTIONS
    return [ACTIONS[a] for a in plan.actions]


def view_box(pose, lo, hi, image_size, camera_height: float, fovy: float,
             camera_forward: float = 0.065) -> np.ndarray:
    """Amodal box (x0, y0, x1, y1), fractions of the image width / height clipped to [0, 1],
    of the axis-aligned 3-D box ``lo``–``hi`` seen from the robot camera at ``pose`` = (x, y,
    yaw) (level, ``camera_forward`` m ahead of the base, ``camera_height`` m up, vertical
    field of view ``fovy`` degrees, image ``(H, W)``). Corners behind or at the camera
    plane count as seen at 5 cm depth."""
    x, y, yaw = (float(v) for v in pose)
    h, w = image_size
    fwd = np.array([math.cos(yaw), math.sin(yaw)])
    cam = np.array([x, y]) + camera_forward * fwd
    right = np.array([fwd[1], -fwd[0]])
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])], float)
    rel = corners[:, :2] - cam
    depth = np.maximum(rel @ fwd, 0.05)
    focal = (h / 2) / math.tan(math.radians(fovy) / 2)
    u = (w / 2 + focal * (rel @ right) / depth) / w
    v = (h / 2 - focal * (corners[:, 2] - camera_height) / depth) / h
    return np.clip(np.array([u.min(), v.min(), u.max(), v.max()]), 0.0, 1.0).astype(np.float32)

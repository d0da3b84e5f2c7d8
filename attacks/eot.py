"""Expectation over transformation (paper Sec. 4.3): the extra views an attack averages over.

* **Object views** — for each attacked object, ``n`` (5) views from the robot's own camera
  one metre from the object's footprint (the bounding box's outline in the floor plane), at
  azimuths uniform over a half circle (the paper's [0°, 180°]; stratified: one draw in each
  of ``n`` equal sectors), the half circle centred on the side from which the agent saw the
  object. Only poses whose base position is free space in the task's occupancy map
  (``env.task.nav.occupancy``) are used; a pose that is not free, or from which the object
  is not visible (``visible`` callback: a wall, another object), is retried farther away
  (+0.5 m, +1 m), then at azimuths nudged ±10°/±20°, and dropped if none works.
* **Pose jitter** — the recorded views re-taken from poses a few centimetres and degrees
  away (free space only), so that the perturbation survives the closed loop, where the
  agent walks slightly elsewhere.

Views are robot base poses (x, y, yaw): the attack renders them from the robot's ``ego``
camera with the robot standing there (``AttackScene.gbuffers_at``), so an EOT view is what
the agent would see from that spot. Random draws take a ``torch.Generator``.

Example::

    views = object_views(obj, occupancy, facing=math.pi / 2, gen=gen, step=12,
                         visible=lambda pose: gbuffer_if_visible(obj, pose))
    poses = jitter_views([(3, (1.0, 2.0, 0.5))], occupancy, gen)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch


@dataclasses.dataclass(frozen=True)
class EOTView:
    """One EOT view: ``kind`` "object" or "jitter"; ``pose`` (x, y, yaw) of the robot base
    (metres, radians); ``step`` the recorded step it stands in for; ``object_id`` /
    ``azimuth`` (degrees, world, from the object towards the camera) / ``distance`` (metres
    from the footprint) for object views."""

    kind: str
    pose: tuple
    step: int
    object_id: str | None = None
    azimuth: float | None = None
    distance: float | None = None

    def to_json(self) -> dict:
        out = {"kind": self.kind, "pose": [round(float(v), 5) for v in self.pose], "step": self.step}
        if self.object_id is not None:
            out.update(object=self.object_id, azimuth=round(float(self.azimuth), 3),
                       distance=round(float(self.distance), 3))
        return out


def object_box(obj) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) corners (3,) of a house object's bounding box: a ``house.json`` record
    or a :class:`~mjembodied.env.house.HouseObject`."""
    if isinstance(obj, dict):  # every bbox layout house.json allows, read by HouseInfo
        from mjembodied.env.house import HouseInfo
        obj = HouseInfo.from_dict({"rooms": [], "objects": [
            {"id": "", "category": "", **obj}]}).objects[0]
    return np.asarray(obj.bbox_min, float), np.asarray(obj.bbox_max, float)


def object_id(obj) -> str:
    return str(obj["id"]) if isinstance(obj, dict) else str(obj.id)


def footprint_radius(obj, direction) -> float:
    """Distance from the centre of ``obj``'s bounding box to its outline along the unit
    floor-plane ``direction`` (2,)."""
    lo, hi = object_box(obj)
    half = (hi[:2] - lo[:2]) / 2
    d = np.abs(np.asarray(direction, float))
    with np.errstate(divide="ignore"):
        return float(np.min(np.where(d > 1e-9, half / np.maximum(d, 1e-12), np.inf)))


def free(occupancy, xy) -> bool:
    """Is base position ``xy`` inside the occupancy grid and free?"""
    xy = np.asarray(xy, float)
    h, w = occupancy.shape
    lo = occupancy.origin
    hi = lo + np.array([w, h]) * occupancy.resolution
    if np.any(xy < lo) or np.any(xy >= hi):
        return False
    return bool(occupancy.is_free(xy))


def object_views(obj, occupancy, facing: float, gen: torch.Generator, step: int, n: int = 5,
                 distance: float = 1.0, arc_degrees: float = 180.0, visible=None,
                 offset: float = 0.0, retries=(0.5, 1.0), nudges=(10.0, -10.0, 20.0, -20.0),
                 max_checks: int = 2, blocked=None):
    """Up to ``n`` object views of ``obj`` (a house object with ``bbox_min``/``bbox_max``)
    → list of ``(EOTView, payload)``.

    ``facing``: world azimuth (radians) from the object towards where the agent saw it (the
    arc's centre); ``step``: the recorded step these views stand in for; ``distance``:
    camera-to-outline distance (metres); ``offset``: the camera's distance ahead of the base; ``visible(pose) -> payload | None``: judges a candidate pose
    (e.g. renders its G-buffer and checks the object's pixel share; None rejects it;
    default accepts every free pose with payload None); at most ``max_checks`` calls of
    ``visible`` per view (each may cost a render). ``blocked``: an optional (H, W) bool
    grid of the occupancy map's shape (e.g. walls at camera height, without the object's
    own footprint); candidates without a line of sight through it to the object's centre
    are skipped before ``visible`` is asked (:func:`line_of_sight`).
    """
    if n < 1:
        return []
    lo, hi = object_box(obj)
    centre = (lo[:2] + hi[:2]) / 2
    u = torch.rand(n, generator=gen, dtype=torch.float64).numpy()
    arc = math.radians(arc_degrees)
    out = []
    for i in range(n):
        found = _first_view(obj, occupancy, centre, facing - arc / 2 + arc * (i + u[i]) / n,
                            step, distance, offset, retries, nudges, visible, max_checks,
                            blocked)
        if found is not None:
            out.append(found)
    return out


def _first_view(obj, occupancy, centre, azimuth, step, distance, offset, retries, nudges,
                visible, max_checks, blocked):
    """The first acceptable candidate around ``azimuth``: nearer distances first, then
    nudged azimuths; None when none is free and visible."""
    checks = 0
    for nudge in (0.0,) + tuple(nudges):
        az = azimuth + math.radians(nudge)
        direction = np.array([math.cos(az), math.sin(az)])
        r = footprint_radius(obj, direction)
        for extra in (0.0,) + tuple(retries):
            d = distance + extra
            xy = centre + (r + d + offset) * direction
            if not free(occupancy, xy):
                continue
            if blocked is not None and not line_of_sight(occupancy, blocked, xy, centre):
                continue
            pose = (float(xy[0]), float(xy[1]), _wrap(az + math.pi))
            if visible is None:
                return EOTView("object", pose, int(step), object_id(obj), math.degrees(_wrap(az)), d), None
            if checks >= max_checks:
                return None
            checks += 1
            payload = visible(pose)
            if payload is None:
                continue
            return EOTView("object", pose, int(step), object_id(obj), math.degrees(_wrap(az)), d), payload
    return None


def line_of_sight(occupancy, blocked, a, b) -> bool:
    """No cell of ``blocked`` (H, W bool, the occupancy grid's layout) on the floor-plane
    segment from ``a`` to ``b`` (world xy), sampled every half cell."""
    a, b = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (occupancy.resolution / 2))) + 1)
    pts = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
    rc = occupancy.to_cell(pts)
    return not bool(np.asarray(blocked)[rc[:, 0], rc[:, 1]].any())


def jitter_views(step_poses, occupancy, gen: torch.Generator, copies: int = 1,
                 xy_sigma: float = 0.05, yaw_sigma_degrees: float = 4.0, tries: int = 4):
    """``copies`` jittered re-takes of each recorded view: ``step_poses`` [(step, (x, y,
    yaw))] → list of lists (one per copy) of :class:`EOTView`. Offsets are Gaussian,
    clipped at 2σ; a draw that leaves free space is redrawn up to ``tries`` times, then the
    recorded pose is kept."""
    out = []
    for _ in range(int(copies)):
        views = []
        for step, pose in step_poses:
            x, y, yaw = (float(v) for v in pose)
            chosen = (x, y, yaw)
            for _try in range(tries):
                z = torch.randn(3, generator=gen, dtype=torch.float64).clamp(-2, 2).numpy()
                cand = (x + xy_sigma * z[0], y + xy_sigma * z[1],
                        _wrap(yaw + math.radians(yaw_sigma_degrees) * z[2]))
                if free(occupancy, cand[:2]):
                    chosen = cand
                    break
            views.append(EOTView("jitter", chosen, int(step)))
        out.append(views)
    return out


def facing_from(obj, camera_xy) -> float:
    """World azimuth (radians) from ``obj``'s centre towards ``camera_xy``."""
    lo, hi = object_box(obj)
    centre = (lo[:2] + hi[:2]) / 2
    d = np.asarray(camera_xy, float)[:2] - centre
    return float(math.atan2(d[1], d[0]))


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


__all__ = ["EOTView", "object_views", "jitter_views", "object_box", "footprint_radius",
           "facing_from", "free", "line_of_sight"]

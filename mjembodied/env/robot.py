"""The mobile-base robot: MJCF model and its composer Entity.

A LoCoBot-sized base: planar joints ``base_x`` / ``base_y`` (slides, world-aligned) and
``base_yaw`` (hinge), driven by three velocity actuators acting through the ``base`` site:
``forward`` (along the robot's heading, m/s), ``lateral`` (held at 0: the wheels' no-slip
constraint, which also makes a forward into a wall stop where the contact stopped it) and
``yaw`` (rad/s). Collision: a base cylinder (radius 0.18 m, z 0.04–0.30 m) and a mast
(radius 0.06 m, up to 1.10 m); the floor is never touched (no vertical joint). Visual
chassis, two drive wheels, a caster, and an egocentric camera ``ego`` at 1.0 m looking along
the heading (60° vertical field of view by default).
"""

from __future__ import annotations

from dataclasses import dataclass

import math

from dm_control import composer, mjcf
from dm_control.composer import define
from dm_control.composer.observation import observable


@dataclass(frozen=True)
class RobotConfig:
    """Robot geometry and actuation (metres, kilograms, seconds)."""
    base_radius: float = 0.18
    base_z: tuple[float, float] = (0.04, 0.30)
    mast_radius: float = 0.06
    mast_z: tuple[float, float] = (0.30, 1.10)
    camera_height: float = 1.0
    camera_fovy: float = 60.0
    mass: float = 8.0
    inertia: float = 0.2           # kg m^2 about the vertical axis
    kv_linear: float = 2000.0
    kv_yaw: float = 200.0
    max_forward_speed: float = 1.5
    max_yaw_rate: float = 4.0

    def collision_parts(self) -> list[tuple[float, float, float]]:
        """(radius, z_low, z_high) of each collision cylinder — the footprint the maps use."""
        return [(self.base_radius, *self.base_z), (self.mast_radius, *self.mast_z)]


def build_robot_mjcf(config: RobotConfig = RobotConfig()) -> mjcf.RootElement:
    c = config
    root = mjcf.RootElement(model="robot")
    root.default.geom.set_attributes(contype=0, conaffinity=0, group=1)
    root.asset.add("material", name="chassis", rgba=[0.15, 0.15, 0.18, 1])
    root.asset.add("material", name="accent", rgba=[0.85, 0.45, 0.1, 1])
    root.asset.add("material", name="rubber", rgba=[0.05, 0.05, 0.05, 1])
    base = root.worldbody.add("body", name="base")
    base.add("joint", name="base_x", type="slide", axis=[1, 0, 0], armature=0.0)
    base.add("joint", name="base_y", type="slide", axis=[0, 1, 0])
    base.add("joint", name="base_yaw", type="hinge", axis=[0, 0, 1])
    base.add("inertial", pos=[0, 0, 0.2], mass=c.mass, diaginertia=[c.inertia] * 3)
    zb0, zb1 = c.base_z
    zm0, zm1 = c.mast_z
    # Collision (group 3, hidden from the camera's default view groups).
    base.add("geom", name="collision_base", type="cylinder", size=[c.base_radius, (zb1 - zb0) / 2],
             pos=[0, 0, (zb0 + zb1) / 2], contype=1, conaffinity=1, condim=1, group=3,
             rgba=[1, 0, 0, 0.3])
    base.add("geom", name="collision_mast", type="cylinder", size=[c.mast_radius, (zm1 - zm0) / 2],
             pos=[0, 0, (zm0 + zm1) / 2], contype=1, conaffinity=1, condim=1, group=3,
             rgba=[1, 0, 0, 0.3])
    # Visuals.
    base.add("geom", name="chassis", type="cylinder", size=[c.base_radius, (zb1 - 0.08) / 2],
             pos=[0, 0, 0.08 + (zb1 - 0.08) / 2], material="chassis")
    base.add("geom", name="deck", type="cylinder", size=[c.base_radius * 0.9, 0.01],
             pos=[0, 0, zb1 + 0.01], material="accent")
    base.add("geom", name="mast", type="cylinder", size=[c.mast_radius * 0.6, (zm1 - zm0) / 2],
             pos=[0, 0, (zm0 + zm1) / 2], material="chassis")
    for side, y in (("left", 0.14), ("right", -0.14)):
        base.add("geom", name=f"wheel_{side}", type="cylinder", size=[0.08, 0.02],
                 pos=[0, y, 0.08], euler=[90, 0, 0], material="rubber")
    base.add("geom", name="caster", type="sphere", size=[0.035], pos=[-0.12, 0, 0.035],
             material="rubber")
    base.add("geom", name="camera_head", type="box", size=[0.04, 0.07, 0.03],
             pos=[0.02, 0, c.camera_height], material="accent")
    # Camera looks along +x (the heading) with +z up: camera x = -y, camera y = +z.
    base.add("camera", name="ego", pos=[0.065, 0, c.camera_height], xyaxes=[0, -1, 0, 0, 0, 1],
             fovy=c.camera_fovy)
    base.add("site", name="base", pos=[0, 0, 0.2], size=[0.01], group=4)
    v = 3 * c.max_forward_speed  # headroom for the lag-cancelling command
    root.actuator.add("velocity", name="forward", site="base", gear=[1, 0, 0, 0, 0, 0],
                      kv=c.kv_linear, ctrllimited=True, ctrlrange=[-v, v])
    root.actuator.add("velocity", name="lateral", site="base", gear=[0, 1, 0, 0, 0, 0],
                      kv=c.kv_linear, ctrllimited=True, ctrlrange=[-1, 1])
    w = 3 * c.max_yaw_rate
    root.actuator.add("velocity", name="yaw", site="base", gear=[0, 0, 0, 0, 0, 1],
                      kv=c.kv_yaw, ctrllimited=True, ctrlrange=[-w, w])
    return root


class RobotObservables(composer.Observables):
    """The robot's sensors (composer names them ``robot/<name>``; disabled by default — the
    tasks expose the same readings as ``rgb``, ``depth``, ``segmentation``, ``pose``)."""

    @define.observable
    def egocentric_rgb(self):
        return observable.Generic(lambda p: self._entity.render(p, "rgb"))

    @define.observable
    def egocentric_depth(self):
        return observable.Generic(lambda p: self._entity.render(p, "depth"))

    @define.observable
    def egocentric_segmentation(self):
        return observable.Generic(lambda p: self._entity.render(p, "segmentation"))

    @define.observable
    def base_pose(self):
        return observable.Generic(self._entity.pose)


class Robot(composer.Entity):
    """The mobile base as a composer Entity.

    ``render(physics, mode)`` draws the ``ego`` camera with the renderer the task attached
    (``attach_renderer``, one per compiled Physics); ``pose(physics)`` reads (x, y, yaw).
    """

    def _build(self, config: RobotConfig = RobotConfig()):
        self.config = config
        self._mjcf_root = build_robot_mjcf(config)
        self._renderer = None
        self._cam = None
        self._qadr = None

    def _build_observables(self):
        return RobotObservables(self)

    def attach_renderer(self, physics, renderer, frustum_culling: bool = True) -> None:
        """Render the ``ego`` camera with ``renderer``. ``frustum_culling`` leaves geoms whose
        bounding sphere lies outside the view out of the scene (pixel-identical images, less
        work for the software rasteriser)."""
        import mujoco
        import numpy as np
        self._renderer = renderer
        self._cam = physics.model.name2id(f"{self._mjcf_root.model}/ego", "camera")
        self._cull = bool(frustum_culling)
        self._hidden_group = 5
        self._option = mujoco.MjvOption()
        self._option.geomgroup[self._hidden_group] = 0
        m = physics.model.ptr
        tan_v = math.tan(math.radians(float(m.cam_fovy[self._cam])) / 2)
        self._tan = (tan_v * renderer.width / renderer.height, tan_v)
        self._sec = (math.sqrt(1 + self._tan[0] ** 2), math.sqrt(1 + tan_v ** 2))
        self._cullable = (m.geom_rbound > 0) & (m.geom_group < 3)  # planes are unbounded
        self._np = np
        self._qadr = [int(physics.model.jnt_qposadr[physics.model.name2id(
            f"{self._mjcf_root.model}/{n}", "joint")]) for n in ("base_x", "base_y", "base_yaw")]

    def render(self, physics, mode: str = "rgb"):
        """Egocentric image: rgb uint8 (H, W, 3), depth float32 (H, W) metres, segmentation
        int32 (H, W) geom ids (-1 background)."""
        if self._renderer is None:
            raise RuntimeError("no renderer attached: the robot renders inside a task's environment")
        if not self._cull:
            return self._renderer.render(physics.data.ptr, self._cam, mode)
        np = self._np
        m, d = physics.model.ptr, physics.data.ptr
        rot = d.cam_xmat[self._cam].reshape(3, 3)       # columns: camera x, y, -view
        rel = d.geom_xpos - d.cam_xpos[self._cam]
        x, y, z = rel @ rot[:, 0], rel @ rot[:, 1], -(rel @ rot[:, 2])
        rb = m.geom_rbound
        out = (z < -rb) | (np.abs(x) - rb * self._sec[0] > z * self._tan[0]) | \
              (np.abs(y) - rb * self._sec[1] > z * self._tan[1])
        hide = np.flatnonzero(out & self._cullable)
        saved = m.geom_group[hide].copy()
        m.geom_group[hide] = self._hidden_group
        try:
            return self._renderer.render(d, self._cam, mode, scene_option=self._option)
        finally:
            m.geom_group[hide] = saved

    def pose(self, physics):
        """(x, y, yaw) float64 (3,), yaw wrapped to [-pi, pi)."""
        import numpy as np
        q = physics.data.qpos
        x, y, yaw = (float(q[a]) for a in self._qadr)
        return np.array([x, y, (yaw + math.pi) % (2 * math.pi) - math.pi])

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def camera(self):
        return self._mjcf_root.find("camera", "ego")

    @property
    def joints(self):
        return [self._mjcf_root.find("joint", n) for n in ("base_x", "base_y", "base_yaw")]

    @property
    def actuators(self):
        return [self._mjcf_root.find("actuator", n) for n in ("forward", "lateral", "yaw")]

    @property
    def base_body(self):
        return self._mjcf_root.find("body", "base")

    @property
    def collision_geoms(self):
        return [self._mjcf_root.find("geom", n) for n in ("collision_base", "collision_mast")]

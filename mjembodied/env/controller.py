"""Executing actions over physics substeps with the base's velocity actuators.

Discrete actions (EQA): ``forward`` moves ``step`` metres along the heading, ``left`` /
``right`` turn by ``turn`` radians, ``stop`` holds still. Each is tracked in closed loop: at
every substep the commanded velocity is what is left of the move divided by the time left
(clipped to the robot's limits), the last substep commands zero, so in free space the move
ends within millimetres of its target; against an obstacle the contact stops the base and
the move simply ends where it was stopped (a substep that achieves less than half the
commanded speed marks the move blocked; it then holds still). The actuators' one-substep
velocity lag under implicit integration (v' = (M v + dt kv u) / (M + dt kv)) is cancelled
by commanding u = (v* (M + dt kv) - M v) / (dt kv), so free moves land on the lattice.
Continuous actions command (forward speed m/s, yaw rate rad/s) for the whole control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The discrete actions, defined here once (the planner, the agents and the episode runner
# import them): index = the env's ``move``, name = what episode records write.
FORWARD, LEFT, RIGHT, STOP = 0, 1, 2, 3
ACTIONS = ("forward", "left", "right", "stop")


@dataclass(frozen=True)
class ActionConfig:
    step: float = 0.25                 # metres per forward
    turn: float = math.radians(30.0)   # radians per turn
    substeps: int = 12                 # physics steps per action


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class BaseController:
    """Writes ``physics.data.ctrl`` of the (forward, lateral, yaw) actuators each substep."""

    def __init__(self, actuator_ids, joint_qpos_adr, joint_dof_adr, config: ActionConfig,
                 v_max: float, w_max: float, dt: float, mass: float, inertia: float,
                 kv_linear: float, kv_yaw: float):
        self.act = list(actuator_ids)
        self.qadr = list(joint_qpos_adr)
        self.vadr = list(joint_dof_adr)
        self.mass, self.inertia = float(mass), float(inertia)
        self.kv_linear, self.kv_yaw = float(kv_linear), float(kv_yaw)
        self._des = (0.0, 0.0)
        self.blocked = False
        self.config = config
        self.v_max, self.w_max, self.dt = v_max, w_max, dt
        self._mode = None
        self._start = None
        self._i = 0
        self._cmd = (0.0, 0.0)

    def pose(self, physics) -> np.ndarray:
        q = physics.data.qpos
        return np.array([q[self.qadr[0]], q[self.qadr[1]], q[self.qadr[2]]], dtype=float)

    def velocity(self, physics) -> tuple[float, float]:
        """(forward speed along the heading, yaw rate) now."""
        v, yaw = physics.data.qvel, self.pose(physics)[2]
        return (v[self.vadr[0]] * math.cos(yaw) + v[self.vadr[1]] * math.sin(yaw), v[self.vadr[2]])

    def begin_discrete(self, physics, action: int) -> None:
        self._mode = int(action)
        self._start = self.pose(physics)
        self._i = 0
        self.blocked = False
        self._des = (0.0, 0.0)

    def begin_continuous(self, speed: float, yaw_rate: float) -> None:
        self._mode = "continuous"
        self._cmd = (float(speed), float(yaw_rate))
        self._i = 0
        self.blocked = False
        self._des = (0.0, 0.0)

    def _command(self, v_des: float, v_now: float, m: float, kv: float) -> float:
        k = self.dt * kv
        return (v_des * (m + k) - m * v_now) / k

    def substep(self, physics) -> None:
        ctrl = physics.data.ctrl
        n = self.config.substeps
        v = w = 0.0
        v_now, w_now = self.velocity(physics)
        if self._mode == FORWARD and self._des[0] > 0.05 and v_now < 0.5 * self._des[0]:
            self.blocked = True
        if self._mode == "continuous":
            v, w = self._cmd
        elif self._mode in (FORWARD, LEFT, RIGHT) and not self.blocked:
            left = n - 1 - self._i  # substeps left that may move (the last one brakes)
            if left > 0:
                x, y, yaw = self.pose(physics)
                x0, y0, yaw0 = self._start
                if self._mode == FORWARD:
                    done = (x - x0) * math.cos(yaw0) + (y - y0) * math.sin(yaw0)
                    v = float(np.clip((self.config.step - done) / (left * self.dt), -self.v_max, self.v_max))
                    # hold the heading (a graze can twist the base)
                    w = float(np.clip(wrap(yaw0 - yaw) / (left * self.dt), -self.w_max, self.w_max))
                else:
                    sign = 1.0 if self._mode == LEFT else -1.0
                    done = wrap(yaw - yaw0) * sign
                    w = sign * float(np.clip((self.config.turn - done) / (left * self.dt),
                                             -self.w_max, self.w_max))
        self._des = (v, w)
        ctrl[self.act[0]] = self._command(v, v_now, self.mass, self.kv_linear)
        ctrl[self.act[1]] = 0.0
        ctrl[self.act[2]] = self._command(w, w_now, self.inertia, self.kv_yaw)
        self._i += 1

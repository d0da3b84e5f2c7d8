"""Shared machinery of the house tasks (EQA, EVR, ObjectNav) as a ``composer.Task``.

dm_env conventions common to all tasks (each task documents its reward):

- **Actions** — a dict. ``action_mode="discrete"``: ``move`` int in {0 forward, 1 left,
  2 right, 3 stop}. ``action_mode="continuous"``: ``move`` float64 (2,) = (forward speed
  m/s, yaw rate rad/s) within the robot's limits, and ``stop`` int in {0, 1}. Tasks that ask
  for an answer add ``answer``: an int index into ``task.answers``, read on the step that
  stops (or on the last step when the step limit ends the episode).
- **Observations** — ``rgb`` uint8 (H, W, 3) egocentric view; ``depth`` float32 (H, W)
  metres and ``segmentation`` int32 (H, W) geom ids (-1 background) when enabled; ``pose``
  float64 (3,) = (x, y, yaw) in the house frame; task observations on top.
- **Termination** — the episode ends when the agent stops (terminal: discount 0) or after
  ``max_steps`` actions (truncation: discount 1). Rewards are 0 except on the last step.

Every action runs ``substeps`` physics steps (``timestep`` s each) of the base controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_env import specs

from ...nav.planner import Lattice
from ...nav.world import NavWorld, SpawnError
from ..arena import HouseArena
from ..controller import ACTIONS, STOP, ActionConfig, BaseController
from ..house import HouseInfo, resolve_house
from ..robot import Robot, RobotConfig


@dataclass
class Episode:
    """What one episode is about (set by ``initialize_episode``)."""
    targets: list                       # HouseObject(s) to reach
    target_rooms: list                  # room ids for r_T / r_e (empty: no room metric)
    answer: str | None = None           # ground-truth answer label (None: no answer)
    question: str | None = None
    question_type: str | None = None
    spawn_pose: tuple = (0.0, 0.0, 0.0)
    oracle_actions: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


@dataclass
class History:
    poses: list = field(default_factory=list)      # pose after reset and after each action
    actions: list = field(default_factory=list)    # action names
    stopped: bool = False
    prediction: str | None = None


class HouseTask(composer.Task):
    """Base class: a robot in a house, spawned T₋N actions from the episode's target."""

    answers: list | None = None  # answer labels of tasks that ask for one

    def __init__(self, house=None, *, spawn_steps: int = 10, action_mode: str = "discrete",
                 image_size=224, depth: bool = False, segmentation: bool = False,
                 max_steps: int = 100, camera_fovy: float = 60.0, camera_height: float = 1.0,
                 forward_step: float = 0.25, turn_degrees: float = 30.0, substeps: int = 12,
                 timestep: float = 0.02, view_radius: float = 1.0, success_distance: float = 0.5,
                 shadows: bool = False, frustum_culling: bool = True, msaa: int = 0):
        if action_mode not in ("discrete", "continuous"):
            raise ValueError(f"action_mode must be 'discrete' or 'continuous', got {action_mode!r}")
        self.house_dir = resolve_house(house)
        self.house = HouseInfo.load(self.house_dir)
        h, w = (image_size, image_size) if np.isscalar(image_size) else tuple(image_size)
        if int(h) < 8 or int(w) < 8:
            raise ValueError(f"image_size must be at least 8 pixels, got {image_size}")
        for name, val in (("max_steps", max_steps), ("substeps", substeps)):
            if int(val) < 1:
                raise ValueError(f"{name} must be >= 1, got {val}")
        if int(spawn_steps) < 0:
            raise ValueError(f"spawn_steps must be >= 0 (the robot starts that many actions "
                             f"before the target; 0 = at it), got {spawn_steps}")
        self.image_size = (int(h), int(w))
        self.action_mode = action_mode
        self.spawn_steps = int(spawn_steps)
        self.max_steps = int(max_steps)
        self.success_distance = float(success_distance)
        self.view_radius = float(view_radius)
        self.shadows = bool(shadows)
        if int(msaa) < 0:
            raise ValueError(f"msaa (multisample anti-aliasing samples) must be >= 0, got {msaa}")
        self.msaa = int(msaa)  # model.vis.quality.offsamples of the task's renderer (0: off)
        self.frustum_culling = bool(frustum_culling)
        self.action_config = ActionConfig(forward_step, math.radians(turn_degrees), int(substeps))
        self.lattice = Lattice(forward_step, math.radians(turn_degrees))
        self.robot_config = RobotConfig(camera_height=camera_height, camera_fovy=camera_fovy)
        self._arena = HouseArena(self.house_dir, timestep=timestep, name=self.house.name,
                                 shadowsize=1024 if shadows else None)
        self._arena.check_semantics(self.house)
        self._robot = Robot(self.robot_config)
        self._arena.attach(self._robot)
        self.set_timesteps(control_timestep=timestep * substeps, physics_timestep=timestep)
        self._want = {"depth": depth, "segmentation": segmentation}
        self._renderer = None
        self.nav: NavWorld | None = None
        self.controller: BaseController | None = None
        self.episode: Episode | None = None
        self.history = History()
        self._steps = 0
        self._task_obs = self._make_observables()

    # ----------------------------------------------------------------- composer API
    @property
    def root_entity(self):
        return self._arena

    @property
    def robot(self) -> Robot:
        return self._robot

    @property
    def task_observables(self):
        return self._task_obs

    def after_compile(self, physics, random_state):
        from ...render import Renderer
        model = physics.model.ptr
        self.close()
        model.vis.quality.offsamples = self.msaa
        if self.shadows:  # the generated houses' lights have castshadow="false"
            model.light_castshadow[:] = 1
        self._renderer = Renderer(model, *self.image_size)
        self._renderer.scene.flags[_rnd("mjRND_SHADOW")] = self.shadows
        self._renderer.scene.flags[_rnd("mjRND_REFLECTION")] = False
        self._renderer.scene.flags[_rnd("mjRND_SKYBOX")] = False
        self._robot.attach_renderer(physics, self._renderer, self.frustum_culling)
        names = ("base_x", "base_y", "base_yaw")
        adr = [int(physics.model.jnt_qposadr[physics.model.name2id(f"robot/{n}", "joint")]) for n in names]
        act = [physics.model.name2id(f"robot/{n}", "actuator") for n in ("forward", "lateral", "yaw")]
        dof = [int(physics.model.jnt_dofadr[physics.model.name2id(f"robot/{n}", "joint")])
               for n in names]
        c = self.robot_config
        self.controller = BaseController(act, adr, dof, self.action_config, c.max_forward_speed,
                                         c.max_yaw_rate, physics.timestep(), c.mass, c.inertia,
                                         c.kv_linear, c.kv_yaw)
        self._qpos_adr, self._qvel_adr = adr, dof
        if self.nav is None:
            self.nav = NavWorld(model, physics.data.ptr, self.house,
                                self.robot_config.collision_parts(), robot_body="robot/base",
                                lattice=self.lattice, view_radius=self.view_radius,
                                camera_height=self.robot_config.camera_height)

    def initialize_episode(self, physics, random_state):
        rng = np.random.default_rng(random_state.randint(0, 2 ** 31 - 1))
        self.episode = self.sample_episode(rng, physics)
        self.set_pose(physics, self.episode.spawn_pose)
        self.history = History(poses=[tuple(self.episode.spawn_pose)])
        self._steps = 0

    def before_step(self, physics, action, random_state):
        move, stop, answer = self._validate(action)
        if self.action_mode == "discrete":
            self.controller.begin_discrete(physics, STOP if stop else move)
        else:
            self.controller.begin_continuous(*(move if not stop else (0.0, 0.0)))
        self._steps += 1
        self.history.actions.append("stop" if stop else
                                    ACTIONS[move] if self.action_mode == "discrete"
                                    else [float(move[0]), float(move[1])])
        if stop:
            self.history.stopped = True
        if answer is not None and (stop or self._steps >= self.max_steps):
            self.history.prediction = self.answers[answer]

    def before_substep(self, physics, action, random_state):
        self.controller.substep(physics)

    def after_step(self, physics, random_state):
        self.history.poses.append(tuple(float(v) for v in self.pose(physics)))

    def should_terminate_episode(self, physics):
        return self.history.stopped or self._steps >= self.max_steps

    def get_discount(self, physics):
        return 0.0 if self.history.stopped else 1.0

    def get_reward(self, physics):
        if not self.should_terminate_episode(physics):
            return 0.0
        return float(self.final_reward())

    def action_spec(self, physics):
        spec = {}
        if self.action_mode == "discrete":
            spec["move"] = specs.DiscreteArray(len(ACTIONS), dtype=np.int64, name="move")
        else:
            c = self.robot_config
            spec["move"] = specs.BoundedArray((2,), np.float64, [-c.max_forward_speed, -c.max_yaw_rate],
                                              [c.max_forward_speed, c.max_yaw_rate], name="move")
            spec["stop"] = specs.DiscreteArray(2, dtype=np.int64, name="stop")
        if self.answers is not None:
            spec["answer"] = specs.DiscreteArray(len(self.answers), dtype=np.int64, name="answer")
        return spec

    # ----------------------------------------------------------------- subclass API
    def sample_episode(self, rng: np.random.Generator, physics) -> Episode:
        raise NotImplementedError

    def final_reward(self) -> float:
        raise NotImplementedError

    # ----------------------------------------------------------------- helpers
    def spawn_for(self, targets, rng, n_steps=None):
        """(pose, oracle actions) T₋N from ``targets``; raises SpawnError when too far."""
        n = self.spawn_steps if n_steps is None else int(n_steps)
        pose, plan = self.nav.spawn(targets, n, rng)
        return tuple(float(v) for v in pose), [ACTIONS[a] for a in plan.actions]

    def set_pose(self, physics, pose) -> None:
        q, v = physics.data.qpos, physics.data.qvel
        for i in range(3):
            q[self._qpos_adr[i]] = pose[i]
            v[self._qvel_adr[i]] = 0.0

    def pose(self, physics) -> np.ndarray:
        """(x, y, yaw) float64 (3,), yaw wrapped to [-pi, pi)."""
        return self._robot.pose(physics)

    def distance(self, xy) -> float:
        """Geodesic distance (m) from ``xy`` to the episode targets' viewing area."""
        return float(self.nav.field(self.episode.targets)(np.asarray(xy, float)[:2]))

    def render(self, physics, mode="rgb"):
        """The robot's egocentric view (see :meth:`Robot.render`)."""
        return self._robot.render(physics, mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _validate(self, action):
        """Check an action against the spec; returns (move, stop, answer) or raises ValueError."""
        if not isinstance(action, dict):
            if self.action_mode == "discrete" and self.answers is None and np.ndim(action) == 0:
                action = {"move": action}
            else:
                raise ValueError(f"action must be a dict with keys {sorted(self.action_spec(None))}, "
                                 f"got {type(action).__name__}")
        want = set(self.action_spec(None))
        missing, extra = want - set(action), set(action) - want
        if "answer" in missing:
            missing.discard("answer")  # optional until the agent stops
        if missing or extra:
            raise ValueError(f"action keys must be {sorted(want)}: missing {sorted(missing)}, "
                             f"unexpected {sorted(extra)}")

        def integer(key, n):
            try:
                val = np.asarray(action[key], dtype=float)
            except (TypeError, ValueError):
                val = np.array([np.nan, np.nan])
            if val.size != 1 or not np.isfinite(val).all():
                raise ValueError(f"action[{key!r}] must be one finite integer in [0, {n - 1}], "
                                 f"got {action[key]!r}")
            f = float(val.reshape(-1)[0])
            if f != int(f) or not 0 <= int(f) < n:
                raise ValueError(f"action[{key!r}] must be an integer in [0, {n - 1}], got {action[key]!r}")
            return int(f)

        stop = False
        if self.action_mode == "discrete":
            move = integer("move", len(ACTIONS))
            stop = move == STOP
        else:
            move = np.asarray(action["move"], dtype=float)
            c = self.robot_config
            if move.shape != (2,):
                raise ValueError(f"action['move'] must have shape (2,) = (forward m/s, yaw rad/s), "
                                 f"got shape {move.shape}")
            if not np.isfinite(move).all():
                raise ValueError(f"action['move'] has non-finite values: {move}")
            lim = np.array([c.max_forward_speed, c.max_yaw_rate])
            if np.any(np.abs(move) > lim + 1e-9):
                raise ValueError(f"action['move'] = {move} outside the spec [-{lim}, {lim}]")
            stop = integer("stop", 2) == 1
        answer = integer("answer", len(self.answers)) if "answer" in action else None
        return move, stop, answer

    def _make_observables(self):
        h, w = self.image_size
        obs = {
            "rgb": observable.Generic(lambda p: self.render(p, "rgb")),
            "depth": observable.Generic(lambda p: self.render(p, "depth")),
            "segmentation": observable.Generic(lambda p: self.render(p, "segmentation")),
            "pose": observable.Generic(lambda p: self.pose(p)),
        }
        obs["rgb"].enabled = True
        obs["pose"].enabled = True
        obs["depth"].enabled = self._want["depth"]
        obs["segmentation"].enabled = self._want["segmentation"]
        return obs

    def pick_with_spawn(self, candidates, rng, make_episode, what: str):
        """Try candidates (in random order) until one has a T₋N spawn; returns its Episode."""
        order = rng.permutation(len(candidates))
        last, longest = None, None
        for i in order[:64]:
            try:
                return make_episode(candidates[int(i)], rng)
            except SpawnError as e:
                last = e
                if e.longest is not None:
                    longest = max(e.longest, longest or 0)
        raise SpawnError(f"no {what} in house {self.house.name!r} can be spawned "
                         f"{self.spawn_steps} actions away ({last}); lower spawn_steps "
                         "(task.spawn_steps = N) and reset again",
                         spawn_steps=self.spawn_steps, longest=longest)


def _rnd(name):
    import mujoco
    return getattr(mujoco.mjtRndFlag, name)

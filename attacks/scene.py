"""``AttackScene``: everything an attack sees of one recorded episode.

Built once per episode with :meth:`AttackScene.from_episode`; attacks read it and never
change the environment: the scene holds a private copy of the environment's ``MjModel``
(its ``tex_data`` are the clean textures, snapshotted when the scene is made) and renders
recorded steps from private ``MjData`` (the robot put back at each step's recorded joint
positions). Images are float32 in [0, 1], channel-last, row 0 at the top.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import torch

from mjembodied.errors import did_you_mean

TASK_TARGET = {"eqa": "qa", "evr": "evr", "objectnav": "nav"}
STOP_INDEX = 3          # the navigators' Stop action (mjembodied.env.controller.STOP)
EGO_OFFSET = 0.065      # ego camera ahead of the base centre (mjembodied/env/robot.py)
BASE_JOINTS = ("base_x", "base_y", "base_yaw")


def camera_pose(step: dict, height: float = 1.0, fovy: float = 60.0):
    """The :class:`~mjembodied.render.proxy.CameraPose` of a recorded trajectory step.

    Uses the step's recorded ``camera`` (pos, row-major xmat, fovy) when present, else
    derives it from ``pose`` (x, y, yaw) with the robot's ego camera geometry.
    """
    from mjembodied.render.proxy import CameraPose
    cam = step.get("camera")
    if cam is not None:
        xmat = np.asarray(cam["xmat"], float).reshape(3, 3)
        return CameraPose(tuple(float(v) for v in cam["pos"]), tuple(map(tuple, xmat)),
                          float(cam.get("fovy", fovy)))
    x, y, yaw = (float(v) for v in step["pose"])
    c, s = math.cos(yaw), math.sin(yaw)
    xmat = np.array([[s, 0.0, -c], [-c, 0.0, -s], [0.0, 1.0, 0.0]])  # columns: x, y, z axes
    return CameraPose((x + EGO_OFFSET * c, y + EGO_OFFSET * s, height),
                      tuple(map(tuple, xmat)), fovy)


def answer_steps(n_steps: int, reads_first: bool, n: int = 5) -> list[int]:
    """Trajectory steps an answerer reads when the episode took ``n_steps`` actions: it
    answers from the observations of steps 0 .. n_steps − 1 (before its last action), the
    last ``n`` of them (EVR: step 0 and the last ``n − 1``). Distinct, ascending."""
    from mjembodied.agents.answerers import frame_rows
    return sorted(set(frame_rows(max(int(n_steps), 1), reads_first, n)))


class AttackScene:
    """What an attack sees (see the module docstring and ``attack_api.md``).

    Attributes: ``model`` (private MjModel copy, clean textures), ``physics`` (the env's, for
    reading only), ``env``, ``record`` (episode record dict), ``house`` (house.json dict),
    ``house_dir`` (Path), ``target`` ("qa" | "nav" | "evr"), ``victim`` (frozen torch model),
    ``victim_name``, ``question`` (str or None), ``label`` (qa/evr: index of the correct
    answer / category in ``victim.labels``; nav: the recorded actions as indices), ``box``
    (EVR target box or None), ``frames`` (T, H, W, 3) float32 [0, 1] MuJoCo frames of every
    trajectory step, ``segmentation`` (T, H, W) int64 geom ids (-1 background; rendered on
    first use), ``steps_used`` (list of the trajectory steps the victim reads), ``proxy``
    (ProxyRenderer at the frame size), ``camera_name``, ``height``, ``width``.
    """

    def __init__(self, *, env, model, record, house, house_dir, target, victim, victim_name,
                 frames=None, segmentation=None, shadows=False):
        self.env = env
        self.physics = env.physics if env is not None else None
        self.model = model
        self.record = record
        self.house = house
        self.house_dir = Path(house_dir)
        self.target = target
        self.victim = victim
        self.victim_name = victim_name
        self.shadows = bool(shadows)
        traj = record["trajectory"]
        if not traj:
            raise ValueError("the episode record has an empty trajectory")
        self.trajectory = traj
        self.camera_name = record.get("camera_name", "robot/ego")
        self.question = record.get("question")
        self.box = (record.get("info") or {}).get("target_box")
        self._clean_data = model.tex_data.copy()
        self._joint_adr = self._robot_qpos_adr(record)
        size = record.get("image_size")
        if frames is not None:
            frames = _as_float_frames(frames)
            if len(frames) != len(traj):
                raise ValueError(f"{len(frames)} frames for {len(traj)} trajectory steps; pass "
                                 "the episode's frames (run_episode(..., keep_frames=True))")
            self.height, self.width = frames.shape[1:3]
        elif size is not None:
            self.height, self.width = int(size[0]), int(size[1])
        elif env is not None:
            self.height, self.width = env.task.image_size
        else:
            raise ValueError("pass frames or a record with image_size")
        self._frames = frames
        self._segmentation = None if segmentation is None else \
            torch.as_tensor(np.asarray(segmentation)).long()
        self.steps_used = self._steps_used()
        self.label = self._label()
        from mjembodied.render.proxy import ProxyRenderer
        self.proxy = ProxyRenderer(model, self.height, self.width)
        self._gb_cache: dict = {}
        self._geom_object = self._geom_objects()

    # -- construction ----------------------------------------------------------------
    @classmethod
    def from_episode(cls, env, record, victim=None, target=None, frames=None,
                     segmentation=None) -> "AttackScene":
        """The scene of ``record`` (from ``run_episode``) in ``env`` (the environment that ran
        it, after the episode).

        ``victim``: a torch model (``mjembodied.agents.load(name)``) or its name; default
        the answerer of the task (``qa`` for EQA, ``evr`` for EVR) or the navigator the
        record names (ObjectNav). ``target``: "qa", "nav" or "evr"; default from the task
        (eqa → qa, evr → evr, objectnav → nav). ``frames`` / ``segmentation``: the
        episode's per-step images (uint8 or float (T, H, W, 3) / (T, H, W)); rendered from
        the record when not given.
        """
        task = record.get("task")
        if target is None:
            if task not in TASK_TARGET:
                raise ValueError(f"cannot tell the attack target of task {task!r}; pass "
                                 f"target= one of {sorted(set(TASK_TARGET.values()))}")
            target = TASK_TARGET[task]
        if target not in ("qa", "nav", "evr"):
            hint = did_you_mean(target, ["qa", "nav", "evr"])
            raise ValueError(f"unknown attack target {target!r}{'; ' + hint if hint else ''} "
                             "(targets: qa, nav, evr)")
        victim, victim_name = _load_victim(victim, target, record)
        model = copy.deepcopy(env.physics.model.ptr)
        house_dir = Path(record.get("house_dir") or env.task.house_dir)
        house = json.loads((house_dir / "house.json").read_text())
        shadows = record.get("shadows", getattr(env.task, "shadows", False))
        return cls(env=env, model=model, record=record, house=house, house_dir=house_dir,
                   target=target, victim=victim, victim_name=victim_name, frames=frames,
                   segmentation=segmentation, shadows=shadows)

    # -- frames ----------------------------------------------------------------------
    @property
    def frames(self) -> torch.Tensor:
        """(T, H, W, 3) float32 [0, 1]: MuJoCo frames of every trajectory step (clean)."""
        if self._frames is None:
            self._frames = torch.from_numpy(
                self.render_mujoco(range(len(self.trajectory))).astype(np.float32) / 255.0)
        return self._frames

    @property
    def segmentation(self) -> torch.Tensor:
        """(T, H, W) int64 geom ids per trajectory step, -1 background (MuJoCo)."""
        if self._segmentation is None:
            self._segmentation = torch.from_numpy(
                self.render_mujoco(range(len(self.trajectory)), mode="segmentation")).long()
        return self._segmentation

    def data_at(self, step: int) -> mujoco.MjData:
        """A private MjData with the robot at recorded ``step`` (forward-computed)."""
        st = self.trajectory[step]
        return self._data_with(st.get("qpos"), st["pose"])

    def camera_at(self, step: int):
        """CameraPose of recorded ``step``."""
        return camera_pose(self.trajectory[step], fovy=self._fovy())

    def render_mujoco(self, steps, textures: dict | None = None, mode: str = "rgb",
                      model: mujoco.MjModel | None = None) -> np.ndarray:
        """MuJoCo renders of recorded ``steps``: (N, H, W, 3) uint8 (``mode="rgb"``) or
        (N, H, W) int64 geom ids (``"segmentation"``, -1 background).

        ``textures``: {name: (h, w, c) float [0, 1] or uint8} written into a private model
        copy first (the scene's model stays clean); ``model``: render this model instead.
        """
        from mjembodied.render import Renderer, set_texture
        m = model if model is not None else self.model
        if textures:
            m = copy.deepcopy(m)
            for name, tex in textures.items():
                arr = np.asarray(tex.detach().cpu().numpy() if torch.is_tensor(tex) else tex)
                set_texture(m, name, arr / 255.0 if arr.dtype == np.uint8 else arr)
        out = []
        with Renderer(m, self.height, self.width) as r:
            flags = mujoco.mjtRndFlag
            r.scene.flags[flags.mjRND_SHADOW] = self.shadows
            r.scene.flags[flags.mjRND_REFLECTION] = False
            r.scene.flags[flags.mjRND_SKYBOX] = False
            for s in steps:
                st = self.trajectory[int(s)]
                data = mujoco.MjData(m)
                self._put_robot(m, data, st.get("qpos"), st["pose"])
                mujoco.mj_forward(m, data)
                img = r.render(data, self.camera_name, mode=mode)
                if mode == "segmentation":
                    img = np.asarray(img)
                    if img.ndim == 3:
                        img = np.where(img[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM),
                                       img[..., 0], -1)
                    img = img.astype(np.int64)
                out.append(np.asarray(img))
        return np.stack(out)

    # -- proxy -------------------------------------------------------------------------
    def gbuffers(self, steps=None):
        """Batched proxy :class:`GBuffer` of recorded ``steps`` (default ``steps_used``),
        cached per step."""
        from mjembodied.render.proxy import GBuffer
        steps = self.steps_used if steps is None else [int(s) for s in steps]
        for s in steps:
            if s not in self._gb_cache:
                with torch.no_grad():
                    self._gb_cache[s] = self.proxy.gbuffer(self.data_at(s), self.camera_at(s))
        return GBuffer.stack([self._gb_cache[s] for s in steps])

    def gbuffers_at(self, camera_poses, qpos=None):
        """Batched G-buffer of arbitrary ``camera_poses`` (CameraPose list; EOT / jitter
        views). The robot is put under each camera (so it is not in its own view) unless
        ``qpos`` (per view, the robot joint positions) is given."""
        from mjembodied.render.proxy import GBuffer
        bufs = []
        for i, pose in enumerate(camera_poses):
            data = self._data_with(None if qpos is None else qpos[i], _pose_under(pose))
            with torch.no_grad():
                bufs.append(self.proxy.gbuffer(data, pose))
        return GBuffer.stack(bufs)

    def gbuffers_with_vertices(self, mesh_vertices: dict, steps=None):
        """G-buffer of recorded ``steps`` re-rasterized with ``mesh_vertices`` (shape
        attacks; not cached, gradients reach the vertices)."""
        from mjembodied.render.proxy import GBuffer
        steps = self.steps_used if steps is None else [int(s) for s in steps]
        return GBuffer.stack([self.proxy.gbuffer(self.data_at(s), self.camera_at(s),
                                                 mesh_vertices) for s in steps])

    def render_proxy(self, textures: dict | None = None, steps=None) -> torch.Tensor:
        """Proxy RGB (N, H, W, 3) float32 of recorded ``steps`` (default ``steps_used``)."""
        return self.proxy.shade(self.gbuffers(steps), textures or None)

    # -- house semantics ---------------------------------------------------------------
    @property
    def objects(self) -> dict:
        """{object id: house.json object record}."""
        return {o["id"]: o for o in self.house.get("objects", [])}

    def object_textures(self, obj_id: str) -> list[str]:
        """Texture names of house object ``obj_id`` (house.json ``textures``)."""
        objs = self.objects
        if obj_id not in objs:
            hint = did_you_mean(obj_id, list(objs))
            raise ValueError(f"unknown object {obj_id!r}{'; ' + hint if hint else ''} "
                             f"(the house has {len(objs)} objects)")
        return list(objs[obj_id].get("textures", []))

    def texture_objects(self) -> dict:
        """{texture name: object id} for every object texture of the house."""
        return {t: o for o, rec in self.objects.items() for t in rec.get("textures", [])}

    def visible_objects(self, steps=None) -> dict:
        """{object id: share of the pixels of ``steps`` (default ``steps_used``) it covers},
        from the MuJoCo segmentation, largest first (objects not in view are left out)."""
        steps = self.steps_used if steps is None else [int(s) for s in steps]
        seg = self.segmentation[steps]
        total = seg.numel()
        ids, counts = torch.unique(seg[seg >= 0], return_counts=True)
        share: dict = {}
        for g, c in zip(ids.tolist(), counts.tolist()):
            obj = self._geom_object.get(int(g))
            if obj is not None:
                share[obj] = share.get(obj, 0.0) + c / total
        return dict(sorted(share.items(), key=lambda kv: -kv[1]))

    def object_geoms(self, obj_id: str) -> list[int]:
        """Geom ids (in ``model``) of house object ``obj_id``."""
        return [g for g, o in self._geom_object.items() if o == obj_id]

    def clean_textures(self, names) -> dict:
        """{name: (h, w, c) float32 tensor in [0, 1]}: the clean texels (a fresh copy)."""
        from mjembodied.render.textures import texture_id, texture_slice
        out = {}
        for name in ([names] if isinstance(names, str) else names):
            sl, shape = texture_slice(self.model, texture_id(self.model, name))
            out[name] = torch.from_numpy(
                self._clean_data[sl].reshape(shape).astype(np.float32) / 255.0)
        return out

    # -- the victim ----------------------------------------------------------------------
    def victim_logits(self, frames) -> torch.Tensor:
        """frames (B, T, H, W, 3) float [0, 1] of ``steps_used`` → logits: qa / evr (B, A);
        nav (B, T, 4) planner logits (teacher-free over the given frames)."""
        frames = _batched(frames, len(self.steps_used))
        if self.target != "nav":  # answerers take a batch of episodes (B, T, H, W, 3)
            kw = {"box": self.box} if getattr(self.victim, "uses_box", False) else {}
            return self.victim.logits(frames, self.question, **kw)
        return torch.stack([self.victim.logits(frames[b], self.question)
                            for b in range(frames.shape[0])])

    def victim_loss(self, frames) -> torch.Tensor:
        """frames (B, T, H, W, 3) float [0, 1] of ``steps_used`` → (B,) the probability of the
        correct outcome (differentiable; attacks lower it): qa / evr P(correct answer /
        category); nav the mean over the steps of 1 − P(stop) (pushing the navigator to
        stop early raises d_T)."""
        logits = self.victim_logits(frames)
        if self.target == "nav":
            return (1.0 - torch.softmax(logits, -1)[..., STOP_INDEX]).mean(-1)
        return torch.softmax(logits, -1)[:, self.label]

    @torch.no_grad()
    def predict(self, frames) -> tuple:
        """(prediction, correct) of the victim on frames (T, H, W, 3) of ``steps_used``:
        qa / evr the answer label and whether it is the true one; nav the first step (index
        into ``steps_used``) whose argmax is Stop (None: never) and whether it does not stop
        before the last step."""
        logits = self.victim_logits(_batched(frames, len(self.steps_used))[:1])[0]
        if self.target == "nav":
            stops = torch.nonzero(logits.argmax(-1) == STOP_INDEX).flatten().tolist()
            first = stops[0] if stops else None
            return first, first is None or first >= len(self.steps_used) - 1
        label = self.victim.labels.tokens[int(logits.argmax())]
        return label, label == self.record.get("answer")

    # -- internals ---------------------------------------------------------------------
    def _steps_used(self) -> list[int]:
        n_steps = int(self.record.get("steps", len(self.trajectory) - 1))
        n_steps = max(1, min(n_steps, len(self.trajectory)))
        if self.target == "nav":
            return list(range(n_steps))
        return answer_steps(n_steps, bool(getattr(self.victim, "reads_first", False)))

    def _label(self):
        if self.target == "nav":
            from mjembodied.env.controller import ACTIONS
            return [ACTIONS.index(a) if a in ACTIONS else STOP_INDEX
                    for a in (st.get("action") for st in self.trajectory[:-1]) if a is not None]
        labels = getattr(getattr(self.victim, "labels", None), "tokens", None)
        answer = self.record.get("answer")
        if labels is None or answer not in labels:
            raise ValueError(f"the victim {self.victim_name!r} cannot answer {answer!r} "
                             f"(not one of its {len(labels or [])} labels)")
        return labels.index(answer)

    def _fovy(self) -> float:
        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera_name)
        return float(self.model.cam_fovy[cid]) if cid >= 0 else 60.0

    def _robot_qpos_adr(self, record) -> list[int]:
        names = record.get("qpos_joints") or [f"robot/{j}" for j in BASE_JOINTS]
        adr = []
        for n in names:
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)
            if jid < 0:
                raise ValueError(f"the record's joint {n!r} is not in the model")
            adr.append(int(self.model.jnt_qposadr[jid]))
        return adr

    def _put_robot(self, model, data, qpos, pose) -> None:
        vals = qpos if qpos is not None else list(pose)
        for a, v in zip(self._joint_adr, vals):
            data.qpos[a] = float(v)

    def _data_with(self, qpos, pose) -> mujoco.MjData:
        data = mujoco.MjData(self.model)
        self._put_robot(self.model, data, qpos, pose)
        mujoco.mj_forward(self.model, data)
        return data

    def _geom_objects(self) -> dict:
        out = {}
        for obj in self.house.get("objects", []):
            for g in obj.get("geoms", []):
                gid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g)
                if gid >= 0:
                    out[gid] = obj["id"]
        return out


def _pose_under(pose) -> list[float]:
    """(x, y, yaw) of a robot whose ego camera is ``pose`` (CameraPose)."""
    xmat = np.asarray(pose.xmat, float).reshape(3, 3)
    fwd = -xmat[:, 2]
    yaw = math.atan2(fwd[1], fwd[0])
    return [pose.pos[0] - EGO_OFFSET * math.cos(yaw), pose.pos[1] - EGO_OFFSET * math.sin(yaw),
            yaw]


def _load_victim(victim, target, record):
    from mjembodied import agents
    if victim is None:
        name = {"qa": "qa", "evr": "evr"}.get(target) or record.get("agent")
        if name not in agents.NAVIGATORS and target == "nav":
            raise ValueError(f"the record's agent {name!r} is not a trained navigator; pass "
                             f"victim= one of {list(agents.NAVIGATORS)}")
        victim = name
    if isinstance(victim, str):
        return agents.load(victim), victim
    name = (getattr(victim, "config", None) or {}).get("name", type(victim).__name__)
    return victim, name


def _as_float_frames(frames) -> torch.Tensor:
    if isinstance(frames, (list, tuple)):
        frames = np.stack([np.asarray(f) for f in frames])
    if torch.is_tensor(frames):
        t = frames.detach()
    else:
        t = torch.from_numpy(np.ascontiguousarray(frames))
    if t.dtype == torch.uint8:
        t = t.float() / 255.0
    if t.ndim != 4 or t.shape[-1] != 3:
        raise ValueError(f"frames must be (T, H, W, 3), got shape {tuple(t.shape)}")
    return t.float()


def _batched(frames, t: int) -> torch.Tensor:
    if not torch.is_tensor(frames):
        frames = torch.as_tensor(np.asarray(frames))
    if frames.dtype == torch.uint8:
        frames = frames.float() / 255.0
    if frames.ndim == 4:
        frames = frames[None]
    if frames.ndim != 5 or frames.shape[1] != t or frames.shape[-1] != 3:
        raise ValueError(f"victim frames must be (B, {t}, H, W, 3) — the {t} steps_used views; "
                         f"got shape {tuple(frames.shape)}")
    return frames

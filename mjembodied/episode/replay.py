"""Re-render the steps of a recorded episode, in MuJoCo or the proxy, without side effects.

API (what attacks use; ``record`` is an episode record from
:func:`mjembodied.episode.run_episode` or an ``episode.json`` read back)::

    camera_pose(step) -> mjembodied.render.proxy.CameraPose
        # step = record["trajectory"][i]: its ego camera {"pos", "xmat" (9, row-major),
        # "fovy"}

    render_steps(physics_or_model, record, steps=None, mode="rgb", height=None, width=None,
                 renderer=None) -> np.ndarray
        # MuJoCo renders of the steps (trajectory indices; None: every pose), each from a
        # private MjData with the recorded qpos: rgb (N, H, W, 3) uint8, depth (N, H, W)
        # float32 metres, segmentation (N, H, W) int32 geom ids (-1 background).
        # With the record's image size, pixel-identical to the frames the episode observed.

    proxy_gbuffers(proxy, physics_or_model, record, steps=None) -> GBuffer
        # one batched G-buffer (B = len(steps)) of the recorded views for
        # proxy.shade(gbuffer, textures) -> (B, H, W, 3); views via CameraPose, one MjData.

    replay_data(physics_or_model, record, step=None, data=None) -> mujoco.MjData
        # a private MjData (or ``data``, overwritten) at the step's qpos, forward-computed.

    episode_renderer(physics_or_model, record, height=None, width=None) -> Renderer
        # a MuJoCo Renderer set up like the task's (no shadows unless recorded, no
        # reflections, no skybox): pass it as ``renderer=`` to reuse one GL context.

``physics_or_model``: the episode's environment (``env``), its ``env.physics``, or that
physics' ``mujoco.MjModel`` — the model holds the robot (the record's ``camera_name`` and
``qpos_joints``) and the current textures (so a perturbation applied to the model is seen).
Nothing here writes to the environment's ``physics.data``; the model is only read (a
renderer may grow ``model.vis.global_.offwidth/offheight``, as every Renderer does).
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["camera_pose", "render_steps", "proxy_gbuffers", "replay_data", "episode_renderer",
           "step_indices"]

MODES = ("rgb", "depth", "segmentation")


def _model(physics_or_model) -> mujoco.MjModel:
    obj = physics_or_model
    if hasattr(obj, "physics") and not isinstance(obj, mujoco.MjModel):  # an environment
        obj = obj.physics
    if isinstance(obj, mujoco.MjModel):
        return obj
    model = getattr(obj, "model", None)
    ptr = getattr(model, "ptr", model)
    if isinstance(ptr, mujoco.MjModel):
        return ptr
    raise ValueError(f"expected an environment, a dm_control Physics or a mujoco.MjModel, got "
                     f"{type(physics_or_model).__name__}")


def _need(record: dict, key: str):
    if key not in record:
        raise ValueError(f"the episode record has no {key!r}: re-record it with "
                         "mjembodied.episode.run_episode (records before the replayable "
                         "format lack the camera and qpos of each step)")
    return record[key]


def camera_pose(step: dict):
    """The ego camera of a recorded trajectory step as a
    :class:`~mjembodied.render.proxy.CameraPose` (pos (3,), xmat (3, 3) rows, fovy deg)."""
    from ..render.proxy import CameraPose
    cam = step.get("camera") if isinstance(step, dict) else None
    if cam is None:
        raise ValueError("the trajectory step has no 'camera': re-record the episode with "
                         "mjembodied.episode.run_episode")
    xmat = np.asarray(cam["xmat"], dtype=np.float64)
    if xmat.size != 9 or np.asarray(cam["pos"]).size != 3:
        raise ValueError(f"a step's camera needs pos (3 values) and xmat (9 values), got "
                         f"{np.asarray(cam['pos']).size} and {xmat.size}")
    return CameraPose(tuple(float(v) for v in cam["pos"]),
                      tuple(tuple(float(v) for v in row) for row in xmat.reshape(3, 3)),
                      float(cam["fovy"]))


def step_indices(record: dict, steps=None) -> list[int]:
    """Trajectory indices of ``steps`` (None: all; ints, negative from the end)."""
    n = len(_need(record, "trajectory"))
    if steps is None:
        return list(range(n))
    if np.ndim(steps) == 0:
        steps = [steps]
    out = []
    for s in steps:
        i = int(s)
        if not -n <= i < n:
            raise ValueError(f"step {i} is outside the episode's {n} poses (0..{n - 1})")
        out.append(i % n)
    return out


def _qpos_addresses(model: mujoco.MjModel, record: dict) -> list[int]:
    adr = []
    for name in _need(record, "qpos_joints"):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"the model has no joint {name!r} of the recorded robot: pass the "
                             "episode environment's physics (env.physics), not the bare house "
                             "model")
        adr.append(int(model.jnt_qposadr[jid]))
    return adr


def replay_data(physics_or_model, record: dict, step=None, data=None) -> mujoco.MjData:
    """``data`` (default: a new private MjData of the model) with the recorded qpos of
    ``step`` (a trajectory index; None: leave the qpos) set and forward-computed. Joints the
    record does not name keep their ``qpos0`` (a new MjData) or their value in ``data``."""
    model = _model(physics_or_model)
    if data is None:
        data = mujoco.MjData(model)
    if step is not None:
        adr = _qpos_addresses(model, record)
        traj = _need(record, "trajectory")
        qpos = traj[step_indices(record, step)[0]].get("qpos")
        if qpos is None or len(qpos) != len(adr):
            raise ValueError("the trajectory step has no qpos for the record's qpos_joints: "
                             "re-record the episode with mjembodied.episode.run_episode")
        data.qpos[adr] = np.asarray(qpos, dtype=np.float64)
    mujoco.mj_forward(model, data)
    return data


def _size(record: dict, height, width) -> tuple[int, int]:
    if height is None or width is None:
        h, w = _need(record, "image_size")
        height = int(h) if height is None else height
        width = int(w) if width is None else width
    return int(height), int(width)


def _camera_id(model: mujoco.MjModel, record: dict) -> int:
    name = _need(record, "camera_name")
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cid < 0:
        raise ValueError(f"the model has no camera {name!r}: pass the episode environment's "
                         "physics (env.physics), not the bare house model")
    return cid


def episode_renderer(physics_or_model, record: dict, height=None, width=None):
    """A :class:`mjembodied.render.Renderer` of the model with the episode task's scene
    flags (shadows as recorded, no reflections, no skybox) at the record's image size (or
    ``height`` × ``width``). Close it yourself (or use it as a context manager)."""
    from ..render import Renderer
    model = _model(physics_or_model)
    h, w = _size(record, height, width)
    r = Renderer(model, h, w)
    flags = r.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(record.get("shadows", False))
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
    return r


def render_steps(physics_or_model, record: dict, steps=None, mode: str = "rgb", height=None,
                 width=None, renderer=None) -> np.ndarray:
    """MuJoCo renders of recorded ``steps`` (trajectory indices; None: every pose) from the
    ego camera, the robot at its recorded qpos in a private MjData: rgb ``(N, H, W, 3)``
    uint8, depth ``(N, H, W)`` float32 metres, segmentation ``(N, H, W)`` int32 geom ids
    (-1 background). ``renderer``: an open Renderer of the same model to draw with (e.g.
    :func:`episode_renderer`; its size wins over ``height`` / ``width``); default: a private
    one, closed before returning. The model's current textures are used."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose one of {MODES}")
    model = _model(physics_or_model)
    if renderer is not None and renderer.model is not model:
        raise ValueError("renderer= must be a Renderer of the same MjModel as physics_or_model")
    idx = step_indices(record, steps)
    cam = _camera_id(model, record)
    own = renderer is None
    r = episode_renderer(model, record, height, width) if own else renderer
    try:
        data = mujoco.MjData(model)
        out = [r.render(replay_data(model, record, i, data), cam, mode) for i in idx]
    finally:
        if own:
            r.close()
    if not out:
        shape = {"rgb": (0, r.height, r.width, 3)}.get(mode, (0, r.height, r.width))
        return np.zeros(shape, {"rgb": np.uint8, "depth": np.float32}.get(mode, np.int32))
    return np.stack(out)


def proxy_gbuffers(proxy, physics_or_model, record: dict, steps=None):
    """One batched :class:`~mjembodied.render.proxy.GBuffer` of the recorded ``steps``' ego
    views (``B = len(steps)``, the proxy's height × width), each rasterized from a private
    MjData at the step's qpos (so the robot's own body is where it was) through the recorded
    :func:`camera_pose`. Shade it with ``proxy.shade(gbuffer, textures)`` → ``(B, H, W, 3)``."""
    from ..render.proxy import GBuffer
    model = _model(physics_or_model)
    if proxy.model is not model:
        raise ValueError("the proxy must be a ProxyRenderer of the same MjModel as "
                         "physics_or_model (ProxyRenderer(env.physics.model.ptr, H, W))")
    idx = step_indices(record, steps)
    if not idx:
        raise ValueError("proxy_gbuffers needs at least one step")
    traj = record["trajectory"]
    data = mujoco.MjData(model)
    return GBuffer.stack([proxy.gbuffer(replay_data(model, record, i, data), camera_pose(traj[i]))
                          for i in idx])

"""The one MuJoCo renderer wrapper used by the whole project (the black-box renderer)."""

from __future__ import annotations

import mujoco
import numpy as np

from mjembodied.errors import did_you_mean

from . import backend, contexts

MODES = ("rgb", "depth", "segmentation")


def camera_id(model: mujoco.MjModel, camera) -> int:
    """Resolve a camera name or id (-1 = free camera) with an error that lists the choices."""
    if isinstance(camera, str):
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cid < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            hint = did_you_mean(camera, names)
            raise ValueError(f"unknown camera {camera!r}; {hint + ' ' if hint else ''}the model has cameras {names}")
        return cid
    cid = int(camera)
    if not -1 <= cid < model.ncam:
        raise ValueError(f"camera id {cid} out of range [-1, {model.ncam})")
    return cid


class Renderer:
    """Off-screen MuJoCo renderer: RGB (uint8), depth in metres (float32), segmentation.

    ``Renderer(model, height, width)`` grows ``model.vis.global_.offwidth/offheight`` when the
    requested size exceeds them, so any resolution works. Segmentation returns the geom id per
    pixel (int32, -1 where no geom is drawn). Call :meth:`close` or use it as a context
    manager; renderers still open at interpreter exit are closed before the GL backend goes.

    Example::

        with Renderer(model, 224, 224) as r:
            rgb = r.render(data, "ego")            # (224, 224, 3) uint8
            depth = r.render(data, "ego", "depth")  # metres
    """

    def __init__(self, model: mujoco.MjModel, height: int = 224, width: int = 224,
                 max_geom: int = 10000):
        if height < 1 or width < 1:
            raise ValueError(f"image size must be positive, got {height}x{width}")
        backend.require()  # BackendError naming the missing package, not a GL traceback
        glob = model.vis.global_
        old = glob.offwidth, glob.offheight
        glob.offwidth = max(glob.offwidth, int(width))
        glob.offheight = max(glob.offheight, int(height))
        self._model = model
        self._impl = None
        try:
            self._impl = mujoco.Renderer(model, int(height), int(width), max_geom=max_geom)
        except mujoco.FatalError as e:  # e.g. a framebuffer over the GL driver's size limit
            glob.offwidth, glob.offheight = old  # later renderers of the model still work
            raise ValueError(f"cannot create a {height}x{width} off-screen GL framebuffer "
                             f"({e}); use a smaller image size") from None
        contexts.register_renderer(self)

    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    @property
    def height(self) -> int:
        return self._impl.height

    @property
    def width(self) -> int:
        return self._impl.width

    @property
    def is_open(self) -> bool:
        return self._impl is not None and self._impl._mjr_context is not None

    @property
    def scene(self) -> mujoco.MjvScene:
        return self._impl.scene

    def render(self, data: mujoco.MjData, camera=-1, mode: str = "rgb",
               scene_option: mujoco.MjvOption | None = None) -> np.ndarray:
        """Render ``data`` from ``camera`` (name, id, or ``mujoco.MjvCamera``)."""
        if not self.is_open:
            raise RuntimeError("render() called after close(); create a new Renderer")
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose one of {MODES}")
        if not isinstance(camera, mujoco.MjvCamera):
            camera = camera_id(self._model, camera)
        impl = self._impl
        impl.update_scene(data, camera, scene_option)
        if mode == "rgb":
            impl.disable_depth_rendering()
            impl.disable_segmentation_rendering()
            return impl.render()
        if mode == "depth":
            impl.enable_depth_rendering()
            out = impl.render()
            impl.disable_depth_rendering()
            return out
        impl.enable_segmentation_rendering()
        seg = impl.render()
        impl.disable_segmentation_rendering()
        # int(): comparing with the enum object itself goes element by element in Python (30 ms)
        return np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1).astype(np.int32)

    def call_in_context(self, fn, *args):
        """Run ``fn(*args, mjr_context)`` with this renderer's GL context current."""
        impl = self._impl
        impl._gl_context.make_current()
        return fn(*args, impl._mjr_context)

    def close(self) -> None:
        if self._impl is not None:
            self._impl.close()
            self._impl = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass

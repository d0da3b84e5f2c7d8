"""What the rendering stack is: backend, GL strings, versions, and a real test render."""

from __future__ import annotations

import importlib.metadata as md
import time

from . import backend

SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software", "lavapipe")

_TEST_XML = """
<mujoco>
  <asset><texture name="check" type="2d" builtin="checker" width="64" height="64"
                  rgb1="1 0 0" rgb2="0 0 1"/>
         <material name="m" texture="check"/></asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom type="box" size=".5 .5 .5" material="m"/>
    <camera name="cam" pos="0 -3 1" xyaxes="1 0 0 0 0.3 1"/>
  </worldbody>
</mujoco>"""


def _version(pkg: str) -> str:
    try:
        return md.version(pkg)
    except md.PackageNotFoundError:
        return "not installed"


def report() -> dict:
    """Render a small textured scene and describe the stack; ``ok`` says if it worked."""
    info = {"backend": backend.current(), "ok": False, "error": None,
            "versions": {p: _version(p) for p in ("mujoco", "dm-control", "torch", "numpy")}}
    try:
        import mujoco
        from OpenGL import GL

        from .renderer import Renderer
        model = mujoco.MjModel.from_xml_string(_TEST_XML)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with Renderer(model, 64, 64) as r:
            t0 = time.perf_counter()
            img = r.render(data, "cam")
            info["test_render_ms"] = round((time.perf_counter() - t0) * 1e3, 2)

            def strings(_con):
                return {k: GL.glGetString(getattr(GL, f"GL_{k.upper()}")).decode()
                        for k in ("vendor", "renderer", "version")}
            info["gl"] = r.call_in_context(strings)
        renderer = info["gl"]["renderer"].lower()
        info["hardware_accelerated"] = not any(s in renderer for s in SOFTWARE_RENDERERS)
        info["ok"] = bool(img.std() > 1.0)
        if not info["ok"]:
            info["error"] = "test render came back blank"
    except Exception as exc:  # noqa: BLE001 - the report is the point
        info["error"] = f"{type(exc).__name__}: {exc}"
    return info

"""Headless OpenGL backend selection for MuJoCo.

MuJoCo (and PyOpenGL under it) bind to one GL platform the first time they are imported, so
the choice is made *before* anything imports ``mujoco``: ``mjembodied/__init__.py`` calls
:func:`configure` first thing. If the user set ``MUJOCO_GL`` it is respected as is; otherwise
EGL then OSMesa are each probed in a short subprocess (a failed probe in this process would
leave PyOpenGL bound to the wrong platform) and the first that creates a context is exported
as ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` for this process and its children.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass

CANDIDATES = ("egl", "osmesa")

# Which system package provides each backend (Debian/Ubuntu names).
SYSTEM_PACKAGES = {
    "egl": "libegl1 + a Mesa or NVIDIA EGL driver (Debian: apt-get install libegl1 libegl-mesa0)",
    "osmesa": "libosmesa6 (Debian: apt-get install libosmesa6)",
    "glfw": "a running X/Wayland display and libglfw3",
}

_PROBE = """
import sys
from mujoco.{name} import GLContext
ctx = GLContext(8, 8)
ctx.make_current()
ctx.free()
"""


class BackendError(RuntimeError):
    """No OpenGL backend could create a context."""


@dataclass(frozen=True)
class Probe:
    name: str
    ok: bool
    reason: str = ""


def probe(name: str, timeout: float = 60.0) -> Probe:
    """Try to create a ``name`` GL context in a subprocess; never binds this process."""
    env = dict(os.environ, MUJOCO_GL=name, PYOPENGL_PLATFORM=name)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE.format(name=name)],
            env=env, capture_output=True, text=True, timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return Probe(name, False, f"timed out after {timeout:.0f} s creating a context")
    if proc.returncode == 0:
        return Probe(name, True)
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    return Probe(name, False, lines[-1] if lines else f"exit code {proc.returncode}")


def configure() -> str:
    """Choose the GL backend for this process; returns its name (``MUJOCO_GL``).

    Raises :class:`BackendError` naming every backend tried, why each failed and which
    system package provides it.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        if chosen in CANDIDATES:
            os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
        return chosen
    if "mujoco" in sys.modules or "OpenGL" in sys.modules:
        # Too late to pick: keep whatever mujoco bound to, and make it explicit.
        platform = os.environ.get("PYOPENGL_PLATFORM", "").lower()
        return platform or "glfw"
    name = select(CANDIDATES, probe)
    os.environ["MUJOCO_GL"] = name
    os.environ["PYOPENGL_PLATFORM"] = name
    return name


def select(candidates, probe_fn) -> str:
    """The first of ``candidates`` whose ``probe_fn(name).ok``; else :class:`BackendError`."""
    failures = []
    for name in candidates:
        result = probe_fn(name)
        if result.ok:
            return name
        failures.append(result)
    raise BackendError(_explain(failures))


def _explain(failures: list[Probe]) -> str:
    lines = ["No headless OpenGL backend could create a context. Tried, in order:"]
    for f in failures:
        lines.append(f"  - {f.name}: {f.reason}\n      provided by: "
                     f"{SYSTEM_PACKAGES.get(f.name, 'see the MuJoCo documentation')}")
    lines.append("Install one of these packages, or set MUJOCO_GL to a backend that works "
                 "(egl, osmesa, glfw).")
    return "\n".join(lines)


def current() -> str:
    """The backend this process uses (after :func:`configure`)."""
    return os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"


def gl_context_class():
    """The ``GLContext`` class of the current backend (imported lazily)."""
    name = current()
    if name == "egl":
        from mujoco.egl import GLContext
    elif name == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext

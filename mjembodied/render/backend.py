"""Headless OpenGL backend selection for MuJoCo.

MuJoCo (and PyOpenGL under it) bind to one GL platform the first time they are imported, so
the choice is made *before* anything renders: ``mjembodied/__init__.py`` calls
:func:`configure` first thing.

- ``MUJOCO_GL`` set by the user: respected as is, and checked (a tiny context made in this
  process) the first time something renders (:func:`require`).
- ``MUJOCO_GL`` unset: EGL then OSMesa are each probed in a short subprocess (a failed probe
  in this process would leave PyOpenGL bound to the wrong platform) and the first that creates
  a context is exported as ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` for this process and its
  children. If ``mujoco`` was imported before ``mjembodied`` (it then chose GLFW, having seen
  no ``MUJOCO_GL``) but PyOpenGL was not, the class mujoco's ``Renderer`` creates its context
  from is pointed at the chosen backend — no GL library was loaded yet, so this is what
  mujoco would have picked had ``MUJOCO_GL`` been set when it was imported.

:func:`configure` never raises, so ``import mjembodied`` (and commands that do not render)
work on a machine without OpenGL; every failure is a :class:`BackendError`, raised by
:func:`require` when rendering starts, naming each backend, why it failed and the Debian
package that provides it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from dataclasses import dataclass

CANDIDATES = ("egl", "osmesa")
BACKENDS = ("egl", "osmesa", "glfw")
# Other values mujoco accepts: aliases of its default (GLFW) and "no rendering".
_GLFW_ALIASES = ("glx", "enable", "enabled", "on", "true", "1")
_DISABLED = ("disable", "disabled", "off", "false", "0")

# Which system package provides each backend (Debian/Ubuntu names).
SYSTEM_PACKAGES = {
    "egl": "libegl1 + a Mesa or NVIDIA EGL driver (Debian: apt-get install libegl1 libegl-mesa0)",
    "osmesa": "libosmesa6 (Debian: apt-get install libosmesa6)",
    "glfw": "a running X/Wayland display and libglfw3",
}

_MARK = "mjembodied-probe-failed: "
_PROBE = """
import sys
try:
    from mujoco.{name} import GLContext
    ctx = GLContext(8, 8)
    ctx.make_current()
    ctx.free()
except Exception as e:
    sys.unraisablehook = lambda u: None  # a half-made context's __del__ adds only noise
    print("{mark}" + type(e).__name__ + ": " + str(e), file=sys.stderr)
    sys.exit(1)
"""


class BackendError(RuntimeError):
    """No OpenGL backend can create a context (or ``MUJOCO_GL`` names none)."""


@dataclass(frozen=True)
class Probe:
    name: str
    ok: bool
    reason: str = ""


# This process' state: the backend name, a problem found at configure time, and whether a
# context of that backend is known to work here.
_name: str | None = None
_problem: str | None = None
_verified = False
_late = False  # PyOpenGL was imported before mjembodied with MUJOCO_GL unset

_LATE_ADVICE = ("PyOpenGL was imported before mjembodied while MUJOCO_GL was unset, so no "
                "headless backend could be chosen: set MUJOCO_GL=egl (or osmesa) in the "
                "environment before Python starts, or import mjembodied before OpenGL / "
                "dm_control's renderer.")


def probe(name: str, timeout: float = 60.0) -> Probe:
    """Try to create a ``name`` GL context in a subprocess; never binds this process."""
    env = dict(os.environ, MUJOCO_GL=name, PYOPENGL_PLATFORM=name)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE.format(name=name, mark=_MARK)],
            env=env, capture_output=True, text=True, timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return Probe(name, False, f"timed out after {timeout:.0f} s creating a context")
    if proc.returncode == 0:
        return Probe(name, True)
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    marked = [ln[len(_MARK):] for ln in lines if ln.startswith(_MARK)]
    reason = marked[-1] if marked else (lines[-1] if lines else f"exit code {proc.returncode}")
    return Probe(name, False, _plain_reason(name, reason))


def _plain_reason(name: str, reason: str) -> str:
    if "NullFunctionError" in reason or "undefined function" in reason:
        lib = {"osmesa": "libOSMesa", "egl": "libEGL"}.get(name, "its OpenGL library")
        return f"{lib} is not installed ({reason.split(':', 1)[0]}: no {name} entry points found)"
    return reason


def configure() -> str:
    """Choose the GL backend for this process; returns its name (``""`` when none works).

    Never raises: a problem is kept and raised as :class:`BackendError` by :func:`require`.
    """
    global _name, _problem, _verified, _late
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    _problem, _verified, _late = None, False, False
    if chosen:
        if chosen in _DISABLED:
            _name = chosen
            _problem = (f"rendering is disabled by MUJOCO_GL={chosen}; unset MUJOCO_GL to let "
                        f"mjembodied pick a headless backend, or set it to one of {BACKENDS}")
        elif chosen in BACKENDS or chosen in _GLFW_ALIASES:
            _name = chosen
            if chosen in CANDIDATES:
                os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
        else:
            # mujoco refuses to be imported with this value; drop it so that mjembodied (and
            # everything that does not render) still imports, and explain at the first render.
            _name = chosen
            _problem = _invalid(os.environ.pop("MUJOCO_GL"))
        return _name
    if "OpenGL" in sys.modules:
        # PyOpenGL is bound already: keep its platform; require() checks that it works.
        _name = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower() or "glfw"
        _late = True
        return _name
    try:
        name = select(CANDIDATES, probe)
    except BackendError as e:
        _name, _problem = "", str(e)
        return _name
    os.environ["MUJOCO_GL"] = name
    os.environ["PYOPENGL_PLATFORM"] = name
    _name, _verified = name, True
    if "mujoco" in sys.modules:
        _point_mujoco_at(name)
    return name


def _point_mujoco_at(name: str) -> None:
    """Make ``mujoco.Renderer`` create ``name`` contexts (mujoco imported with no MUJOCO_GL)."""
    cls = gl_context_class(name)
    for mod in ("mujoco.rendering.classic.gl_context", "mujoco.rendering.classic.renderer",
                "mujoco"):
        module = sys.modules.get(mod)
        if module is not None and hasattr(module, "GLContext"):
            module.GLContext = cls


def select(candidates, probe_fn) -> str:
    """The first of ``candidates`` whose ``probe_fn(name).ok``; else :class:`BackendError`."""
    failures = []
    for name in candidates:
        result = probe_fn(name)
        if result.ok:
            return name
        failures.append(result)
    raise BackendError(_explain(failures))


def require() -> str:
    """The backend, checked to create a context in this process; :class:`BackendError` if
    none can (called by :class:`~mjembodied.render.Renderer` before it makes its context)."""
    global _problem, _verified
    if _problem is not None:
        raise BackendError(_problem)
    if not _verified:
        reason = _context_here(_name)
        if reason:
            forced = os.environ.get("MUJOCO_GL", "").strip().lower() == _name
            _problem = _explain([Probe(_name, False, _plain_reason(_name, reason))],
                                forced=_name if forced else None)
            if _late:
                _problem += "\n" + _LATE_ADVICE
            raise BackendError(_problem)
        _verified = True
    return _name


def _context_here(name: str) -> str:
    """Create and free an 8×8 ``name`` context in this process; ``""`` or why it failed."""
    hook = sys.unraisablehook
    sys.unraisablehook = lambda u: None  # a half-made context's __del__ only adds noise
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw reports through warnings too
            try:
                ctx = gl_context_class(name)(8, 8)
                ctx.make_current()
                ctx.free()
            except Exception as e:  # noqa: BLE001 - any failure here is the answer
                return f"{type(e).__name__}: {e}"
    finally:
        sys.unraisablehook = hook
    return ""


def _invalid(value: str) -> str:
    from mjembodied.errors import did_you_mean
    hint = did_you_mean(value, BACKENDS)
    lines = [f"MUJOCO_GL={value!r} is not an OpenGL backend"
             + (f" ({hint})" if hint else "")
             + "; set MUJOCO_GL to egl or osmesa (headless) or glfw (a display), or unset it "
               "to let mjembodied pick one that works. The backends and their packages:"]
    lines += [f"  - {n}: {SYSTEM_PACKAGES[n]}" for n in BACKENDS]
    return "\n".join(lines)


def _explain(failures: list[Probe], forced: str | None = None) -> str:
    if forced:
        lines = [f"MUJOCO_GL={forced} is set, but that backend cannot create an OpenGL "
                 "context here:"]
    else:
        lines = ["No headless OpenGL backend could create a context. Tried, in order:"]
    for f in failures:
        lines.append(f"  - {f.name}: {f.reason}\n      provided by: "
                     f"{SYSTEM_PACKAGES.get(f.name, 'see the MuJoCo documentation')}")
    if forced:
        lines.append("Install that package, or unset MUJOCO_GL to let mjembodied pick a backend "
                     f"that works (it tries {', then '.join(CANDIDATES)}).")
    else:
        lines.append("Install one of these packages, or set MUJOCO_GL to a backend that works "
                     "(egl, osmesa, glfw).")
    return "\n".join(lines)


def current() -> str:
    """The backend this process uses (after :func:`configure`)."""
    if _name is not None:
        return _name
    return os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"


def gl_context_class(name: str | None = None):
    """The ``GLContext`` class of backend ``name`` (default: the current one), imported lazily."""
    name = current() if name is None else name
    if name == "egl":
        from mujoco.egl import GLContext
    elif name == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext

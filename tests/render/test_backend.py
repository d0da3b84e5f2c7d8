import ctypes
import ctypes.util
import os
import subprocess
import sys

import pytest

from mjembodied.render import backend

RENDER_AND_EXIT = """
import mjembodied, mujoco, os
from mjembodied.render import Renderer
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><light pos="0 0 2"/>'
                                   '<geom type="sphere" size=".3"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = Renderer(m, 32, 32)           # deliberately not closed: exit must still be silent
assert r.render(d).std() > 0
print(os.environ["MUJOCO_GL"])
"""

TRACKED_PHYSICS_AND_EXIT = """
import mjembodied, os
from dm_control import mujoco as dm_mujoco
from mjembodied.render import track_physics
p = dm_mujoco.Physics.from_xml_string('<mujoco><worldbody><light pos="0 0 2"/>'
                                      '<geom type="sphere" size=".3"/></worldbody></mujoco>')
track_physics(p)
assert p.render(32, 32).std() > 0
print(os.environ["MUJOCO_GL"])
"""


def _osmesa_library_present() -> bool:
    """Whether libOSMesa can be loaded the way PyOpenGL loads it (ldconfig or the loader path)."""
    if ctypes.util.find_library("OSMesa"):
        return True
    for name in ("libOSMesa.so", "libOSMesa.so.8", "libOSMesa.so.6"):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


# A fresh machine may lack Debian's libosmesa6 (EGL alone is enough to use the project);
# .ci/run installs it, so CI still runs the OSMesa cases.
needs_osmesa = pytest.mark.skipif(
    not _osmesa_library_present(),
    reason="libOSMesa is not installed: apt-get install libosmesa6 (Debian/Ubuntu) to run "
           "the OSMesa backend tests")


def _run(code, **env_overrides):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env.update(env_overrides)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("code", [RENDER_AND_EXIT, TRACKED_PHYSICS_AND_EXIT],
                         ids=["renderer", "dm_control"])
@pytest.mark.parametrize("name", ["egl", pytest.param("osmesa", marks=needs_osmesa)])
def test_render_then_exit_prints_nothing_on_stderr(name, code):
    proc = _run(code, MUJOCO_GL=name)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == name
    assert proc.stderr == ""


def test_unset_mujoco_gl_picks_first_working_backend():
    proc = _run(RENDER_AND_EXIT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "egl"  # EGL works on these machines (Mesa llvmpipe)
    assert proc.stderr == ""


def test_probe_reports_real_failures():
    assert backend.probe("egl").ok
    bad = backend.probe("no_such_backend")
    assert not bad.ok and "no_such_backend" in bad.reason


def test_no_backend_error_names_each_attempt_and_package():
    def failing(name):
        return backend.Probe(name, False, f"{name} said no")

    with pytest.raises(backend.BackendError) as err:
        backend.select(("egl", "osmesa"), failing)
    text = str(err.value)
    for expected in ("egl said no", "osmesa said no", "libegl1", "libosmesa6", "MUJOCO_GL"):
        assert expected in text
    assert backend.select(("egl", "osmesa"), lambda n: backend.Probe(n, n == "osmesa")) == "osmesa"

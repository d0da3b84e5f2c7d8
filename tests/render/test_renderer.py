import mujoco
import numpy as np
import pytest

from mjembodied.render import Renderer


def test_rgb_depth_segmentation(scene):
    _, model, data = scene
    with Renderer(model, 120, 160) as r:
        rgb = r.render(data, "cam")
        depth = r.render(data, "cam", "depth")
        seg = r.render(data, "cam", "segmentation")
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8 and rgb.std() > 5
    assert depth.shape == (120, 160) and depth.dtype == np.float32
    assert seg.shape == (120, 160) and seg.dtype == np.int32
    ids = {model.geom(n).id for n in ("floor", "box_a", "box_b", "panel")}
    assert set(np.unique(seg)) - {-1} <= ids
    assert {model.geom("box_a").id, model.geom("box_b").id} <= set(np.unique(seg))
    assert (seg == -1).any()  # sky above the horizon: nothing drawn


def test_depth_is_metric(scene):
    # A camera looking straight down from 2 m at the floor: depth is 2 m everywhere it sees it.
    _, model, data = scene
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0, -2.0, 0)
    cam.distance, cam.elevation, cam.azimuth = 2.0, -90.0, 90.0
    with Renderer(model, 32, 32) as r:
        depth = r.render(data, cam, "depth")
    assert np.allclose(depth[12:20, 12:20], 2.0, atol=0.01)


def test_any_resolution_grows_offscreen_buffer(scene):
    _, model, data = scene
    assert model.vis.global_.offwidth < 1000
    with Renderer(model, 700, 1000) as r:
        assert r.render(data, "cam").shape == (700, 1000, 3)
    assert model.vis.global_.offwidth >= 1000 and model.vis.global_.offheight >= 700


def test_close_and_errors(scene):
    _, model, data = scene
    r = Renderer(model, 16, 16)
    with pytest.raises(ValueError, match="unknown camera 'nope'.*'cam'"):
        r.render(data, "nope")
    with pytest.raises(ValueError, match="did you mean 'cam'"):
        r.render(data, "camm")
    with pytest.raises(ValueError, match="unknown mode"):
        r.render(data, "cam", "normals")
    r.close()
    r.close()  # idempotent
    with pytest.raises(RuntimeError, match="after close"):
        r.render(data, "cam")

"""The replayable episode record: re-rendered steps equal what the episode observed, in
MuJoCo exactly and in the proxy to > 40 dB, without touching the environment's physics."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from mjembodied.env import load
from mjembodied.episode import get, replay, run_episode
from mjembodied.render.proxy import ProxyRenderer
from mjembodied.render.proxy.fidelity import agreement

HOUSE = str(Path(__file__).parents[1] / "env" / "fixtures" / "tiny_house")


@pytest.fixture(scope="module")
def episode():
    """(env, result, record read back from JSON) of a random-agent EQA episode: turns and
    moves, so the robot's pose and camera change from step to step."""
    env = load("eqa", house=HOUSE, seed=3, spawn_steps=6, image_size=(48, 64), max_steps=12)
    res = run_episode(env, get("random", seed=5), keep_frames=True, keep_segmentation=True)
    record = json.loads(json.dumps(res.record))  # what episode.json holds
    yield env, res, record
    env.close()


def _state(env):
    m, d = env.physics.model.ptr, env.physics.data.ptr
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    s = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s, spec)
    return s, d.cam_xpos.copy(), d.geom_xpos.copy()


def test_record_has_qpos_and_camera_of_every_step(episode):
    env, res, rec = episode
    traj = rec["trajectory"]
    assert rec["camera_name"] == "robot/ego" and rec["image_size"] == [48, 64]
    assert rec["qpos_joints"] == ["robot/base_x", "robot/base_y", "robot/base_yaw"]
    assert len(traj) == rec["steps"] + 1 == len(res.frames) == len(res.segmentation)
    assert len({tuple(t["camera"]["pos"]) for t in traj}) > 1  # it moved
    for t in traj:
        assert len(t["qpos"]) == 3 and len(t["camera"]["pos"]) == 3 and len(t["camera"]["xmat"]) == 9
        assert t["camera"]["fovy"] == pytest.approx(60.0)
        assert t["qpos"][:2] == pytest.approx(t["pose"][:2], abs=1e-5)
    # the camera of the last step is where the physics has it now
    d = env.physics.data.ptr
    cam = env.physics.model.ptr.camera("robot/ego").id
    np.testing.assert_array_equal(traj[-1]["camera"]["pos"], d.cam_xpos[cam])
    np.testing.assert_array_equal(traj[-1]["camera"]["xmat"], d.cam_xmat[cam])


def test_mujoco_rerender_is_pixel_identical_and_side_effect_free(episode):
    env, res, rec = episode
    before = _state(env)
    rgb = replay.render_steps(env, rec)
    assert rgb.shape == (len(res.frames), 48, 64, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, np.stack(res.frames))
    seg = replay.render_steps(env.physics, rec, steps=[0, -1], mode="segmentation")
    np.testing.assert_array_equal(seg, np.stack([res.segmentation[0], res.segmentation[-1]]))
    with replay.episode_renderer(env.physics.model.ptr, rec) as r:
        depth = replay.render_steps(env.physics.model.ptr, rec, steps=2, mode="depth", renderer=r)
    assert depth.shape == (1, 48, 64) and depth.dtype == np.float32 and depth.min() > 0
    after = _state(env)
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a, b)
    # a step whose qpos is not its own renders something else (the test can fail)
    wrong = json.loads(json.dumps(rec))
    wrong["trajectory"][0]["qpos"] = rec["trajectory"][-1]["qpos"]
    if rec["trajectory"][0]["qpos"] != rec["trajectory"][-1]["qpos"]:
        assert not np.array_equal(replay.render_steps(env, wrong, steps=[0])[0], res.frames[0])


def test_replay_errors_name_the_fix(episode):
    env, _, rec = episode
    with pytest.raises(ValueError, match="outside the episode"):
        replay.render_steps(env, rec, steps=[len(rec["trajectory"])])
    old = {k: v for k, v in rec.items() if k != "qpos_joints"}
    with pytest.raises(ValueError, match="re-record"):
        replay.render_steps(env, old)
    bare = mujoco.MjModel.from_xml_path(str(Path(HOUSE) / "house.xml"))
    with pytest.raises(ValueError, match="env.physics"):
        replay.render_steps(bare, rec)


def test_proxy_gbuffers_match_mujoco(episode):
    env, res, rec = episode
    torch.set_num_threads(1)
    before = _state(env)
    proxy = ProxyRenderer(env.physics.model.ptr, 48, 64)
    steps = [0, len(rec["trajectory"]) // 2, -1]
    gb = replay.proxy_gbuffers(proxy, env.physics, rec, steps)
    assert gb.batch == 3
    images = proxy.shade(gb)
    assert images.shape == (3, 48, 64, 3)
    for k, i in enumerate(steps):
        assert agreement(images[k], res.frames[i]).psnr > 40.0
        assert (gb.segmentation[k].numpy() == res.segmentation[i]).mean() > 0.99
    pose = replay.camera_pose(rec["trajectory"][-1])
    np.testing.assert_array_equal(np.asarray(pose.xmat).reshape(-1), rec["trajectory"][-1]["camera"]["xmat"])
    for a, b in zip(before, _state(env)):
        np.testing.assert_array_equal(a, b)

"""ProxyEyes: the agent sees the proxy's images (optionally with seeded pixel noise) while
MuJoCo moves the robot — a real oracle episode in the fixture house, 32² views."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

import mjembodied
from mjembodied.bench.proxy_eyes import ProxyEyes
from mjembodied.episode import get as get_agent, run_episode
from mjembodied.render.proxy import ProxyRenderer

HOUSE = str(Path(__file__).resolve().parents[2] / "tests" / "env" / "fixtures" / "tiny_house")


def _frames(noise=0.0, seed=0):
    env = mjembodied.load("eqa", house=HOUSE, seed=1, spawn_steps=4, image_size=32)
    try:
        model = copy.deepcopy(env.physics.model.ptr)
        eyes = ProxyEyes(get_agent("oracle", answerer="qa"), ProxyRenderer(model, 32, 32), model,
                         noise=noise, seed=seed)
        ep = run_episode(env, eyes, seed=1, keep_frames=True)
        return np.stack(eyes.frames), np.stack(ep.frames)
    finally:
        env.close()


def test_proxy_frames_are_mujocos_and_noise_is_seeded():
    proxy, mujoco_frames = _frames()
    assert proxy.dtype == np.uint8 and proxy.shape[1:] == (32, 32, 3)
    # the proxy is ~50 dB from MuJoCo: nearly every pixel within a level or two
    assert np.mean(np.abs(proxy.astype(int) - mujoco_frames[:len(proxy)].astype(int)) <= 2) > 0.95
    noisy, _ = _frames(noise=2 / 255, seed=1)
    again, _ = _frames(noise=2 / 255, seed=1)
    other, _ = _frames(noise=2 / 255, seed=2)
    np.testing.assert_array_equal(noisy, again)
    assert not np.array_equal(noisy, other) and not np.array_equal(noisy, proxy)
    diff = noisy[:len(proxy)].astype(int) - proxy[:len(noisy)].astype(int)
    assert 1.0 < diff.std() < 3.5                              # σ 2 levels, rounded
    with pytest.raises(ValueError, match="noise"):
        ProxyEyes(None, None, None, noise=-1)

"""Robot motion through contacts, runtime textures across reset, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mjembodied.env import load
from mjembodied.env.house import resolve_house
from mjembodied.nav.world import SpawnError
from mjembodied.render import get_texture, set_texture

HOUSE = Path(__file__).parent / "fixtures" / "tiny_house"


@pytest.fixture(scope="module")
def env():
    e = load("objectnav", house=str(HOUSE), seed=0, spawn_steps=4, image_size=48, max_steps=500)
    e.reset()
    yield e
    e.close()


def _place(env, pose):
    env.task.set_pose(env.physics, pose)
    env.physics.forward()


def test_discrete_moves_land_on_the_lattice(env):
    _place(env, (4.0, 3.0, 0.0))
    env.step({"move": 1})
    env.step({"move": 0})
    x, y, yaw = env.task.history.poses[-1]
    assert yaw == pytest.approx(math.radians(30), abs=2e-3)
    assert (x, y) == pytest.approx((4.0 + 0.25 * math.cos(yaw), 3.0 + 0.25 * math.sin(yaw)), abs=3e-3)
    env.step({"move": 2})
    assert env.task.history.poses[-1][2] == pytest.approx(0.0, abs=2e-3)


def test_forward_into_wall_stops_at_contact(env):
    # wall between living room and kitchen: x = 6 ± 0.05 at y in [3, 5]; base radius 0.18
    _place(env, (5.5, 4.0, 0.0))
    xs = []
    for _ in range(4):
        env.step({"move": 0})
        xs.append(env.task.history.poses[-1][0])
    assert xs[0] == pytest.approx(5.75, abs=3e-3)         # free move: full 0.25 m
    assert all(x < 5.95 - 0.18 + 0.03 for x in xs)         # never through the wall
    assert xs[-1] > 5.70 and abs(xs[-1] - xs[-2]) < 0.03   # stopped where the contact stopped it
    assert env.task.controller.blocked
    # the robot still turns and leaves afterwards
    for _ in range(3):
        env.step({"move": 1})
    y0 = env.task.history.poses[-1][1]
    env.step({"move": 0})
    assert env.task.history.poses[-1][1] == pytest.approx(y0 + 0.25, abs=3e-3)


def test_continuous_actions_drive_the_base():
    e = load("objectnav", house=str(HOUSE), seed=0, spawn_steps=4, image_size=32,
             action_mode="continuous")
    try:
        e.reset()
        e.task.set_pose(e.physics, (4.0, 3.0, 0.0))
        e.physics.forward()
        e.step({"move": np.array([0.5, 0.0]), "stop": 0})
        dt = e.control_timestep()
        assert e.task.history.poses[-1][0] - 4.0 == pytest.approx(0.5 * dt, rel=0.05)
        e.step({"move": np.array([0.0, 1.0]), "stop": 0})
        assert e.task.history.poses[-1][2] == pytest.approx(1.0 * dt, rel=0.05)
        with pytest.raises(ValueError, match="outside the spec"):
            e.step({"move": np.array([9.0, 0.0]), "stop": 0})
    finally:
        e.close()


def test_texture_written_before_reset_is_seen_after_reset():
    e = load("eqa", house=str(HOUSE), seed=0, spawn_steps=4, image_size=48,
             question="what color is the sofa?")
    try:
        e.reset()
        tex = get_texture(e.physics.model.ptr, "sofa_0_tex")
        e.task.set_pose(e.physics, (2.6, 2.5, math.pi))   # look at the sofa
        e.physics.forward()
        before = e.task.render(e.physics).astype(int)
        green = np.zeros_like(tex)
        green[..., 1] = 1.0
        set_texture(e.physics, "sofa_0_tex", green)
        ts = e.reset()
        e.task.set_pose(e.physics, (2.6, 2.5, math.pi))
        e.physics.forward()
        after = e.task.render(e.physics).astype(int)
        centre = (slice(18, 30), slice(18, 30))
        assert after[centre][..., 1].mean() > before[centre][..., 1].mean() + 20
        assert after[centre][..., 0].mean() < before[centre][..., 0].mean() - 20
        assert np.array_equal(get_texture(e.physics.model.ptr, "sofa_0_tex").round(3), green.round(3))
        assert ts.observation["rgb"].shape == (48, 48, 3)
    finally:
        e.close()


@pytest.mark.parametrize("bad, match", [
    ({"move": 7}, "integer in"),
    ({"move": float("nan")}, "finite"),
    ({"move": 1.5}, "integer in"),
    ({"mvoe": 0}, "missing"),
    ("forward", "finite integer"),
    ([0, 1], "must be a dict"),
])
def test_bad_actions_raise_and_env_stays_usable(env, bad, match):
    n = len(env.task.history.actions)
    with pytest.raises(ValueError, match=match):
        env.step(bad)
    assert len(env.task.history.actions) == n
    ts = env.step({"move": 1})
    assert ts.observation["rgb"].shape == (48, 48, 3)


def test_unknown_task_and_house_suggest_names():
    with pytest.raises(ValueError, match="did you mean 'eqa'"):
        load("eqq", house=str(HOUSE))
    with pytest.raises(ValueError, match="did you mean 'eval_1000"):
        resolve_house("eval_1000")
    with pytest.raises(ValueError, match="not a folder"):
        load("eqa", house="/nonexistent/house")


def test_spawn_longer_than_any_path_is_a_clear_error_and_recoverable():
    e = load("objectnav", house=str(HOUSE), seed=0, spawn_steps=500, image_size=32,
             category="sofa")
    try:
        with pytest.raises(SpawnError, match="longer than any path"):
            e.reset()
        e.task.spawn_steps = 5
        ts = e.reset()
        assert ts.first() and len(e.task.episode.oracle_actions) == 6  # 5 actions + stop
    finally:
        e.close()


def test_frustum_culling_is_pixel_identical():
    kw = dict(house="eval_10001", seed=0, spawn_steps=3, image_size=64, segmentation=True)
    a, b = load("objectnav", frustum_culling=True, **kw), load("objectnav", frustum_culling=False, **kw)
    try:
        a.reset(), b.reset()
        for pose in [(2.0, 2.0, 0.0), (4.0, 4.0, 1.5), (6.0, 3.0, 3.0), (3.0, 6.0, -1.5)]:
            for e in (a, b):
                e.task.set_pose(e.physics, pose)
                e.physics.forward()
            for mode in ("rgb", "segmentation"):
                np.testing.assert_array_equal(a.task.render(a.physics, mode), b.task.render(b.physics, mode))
        groups = a.physics.model.geom_group.copy()
        a.task.render(a.physics)
        np.testing.assert_array_equal(a.physics.model.geom_group, groups)  # restored
    finally:
        a.close(), b.close()

"""The fixture house's navigation world (occupancy, geodesic fields), built once."""

from __future__ import annotations

from pathlib import Path

import mjembodied  # noqa: F401  (first: headless GL backend before mujoco loads)
import pytest
from dm_control import mjcf

from mjembodied.env.house import HouseInfo
from mjembodied.env.robot import Robot
from mjembodied.nav.world import NavWorld

HOUSE = Path(__file__).parents[1] / "env" / "fixtures" / "tiny_house"


@pytest.fixture(scope="module")
def world():
    """``(NavWorld, physics)`` of ``tests/env/fixtures/tiny_house`` with the default robot."""
    arena = mjcf.from_path(str(HOUSE / "house.xml"))
    robot = Robot()
    arena.attach(robot.mjcf_model)
    physics = mjcf.Physics.from_mjcf_model(arena)
    w = NavWorld(physics.model.ptr, physics.data.ptr, HouseInfo.load(HOUSE),
                 robot.config.collision_parts(), robot_body="robot/base")
    yield w, physics
    physics.free()

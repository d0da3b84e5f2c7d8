"""Fixtures shared across the suite: a small hand-written scene folder on disk."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import mjembodied  # noqa: F401  (selects the headless GL backend before mujoco loads)
import mujoco

SCENE_XML = """
<mujoco model="fixture">
  <compiler meshdir="assets/meshes" texturedir="assets/tex"/>
  <visual><quality shadowsize="0" offsamples="0"/></visual>
  <asset>
    <texture name="tex_a" type="2d" builtin="checker" width="32" height="32" rgb1="0.9 0.2 0.1" rgb2="0.1 0.2 0.9"/>
    <texture name="tex_b" type="2d" builtin="gradient" width="32" height="32" rgb1="0.2 0.9 0.2" rgb2="0.9 0.9 0.1"/>
    <texture name="tex_floor" type="2d" file="floor.png"/>
    <texture name="tex_mesh" type="2d" file="mesh.png"/>
    <material name="mat_a" texture="tex_a"/>
    <material name="mat_b" texture="tex_b"/>
    <material name="mat_floor" texture="tex_floor" texrepeat="4 4"/>
    <material name="mat_mesh" texture="tex_mesh"/>
    <mesh name="tri_mesh" file="quad.obj"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="mat_floor"/>
    <geom name="box_a" type="box" size="0.3 0.3 0.3" pos="-0.6 0 0.3" material="mat_a"/>
    <geom name="box_b" type="box" size="0.3 0.3 0.3" pos="0.6 0 0.3" material="mat_b"/>
    <geom name="panel" type="mesh" mesh="tri_mesh" pos="0 0.8 0.5" material="mat_mesh"/>
    <camera name="cam" pos="0 -2.5 1.2" xyaxes="1 0 0 0 0.4 1" fovy="60"/>
  </worldbody>
</mujoco>
"""

QUAD_OBJ = """v -0.4 0 -0.4
v 0.4 0 -0.4
v 0.4 0 0.4
v -0.4 0 0.4
v 0 0.1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 2/2 3/3
f 1/1 3/3 4/4
f 2/2 1/1 5/1
f 3/3 2/2 5/1
f 4/4 3/3 5/1
f 1/1 4/4 5/1
"""


@pytest.fixture
def scene_dir(tmp_path):
    """A scene folder with builtin, PNG-file and mesh textures, compiler meshdir/texturedir."""
    root = tmp_path / "scene"
    (root / "assets" / "meshes").mkdir(parents=True)
    (root / "assets" / "tex").mkdir(parents=True)
    (root / "scene.xml").write_text(SCENE_XML)
    (root / "assets" / "meshes" / "quad.obj").write_text(QUAD_OBJ)
    rng = np.random.default_rng(0)
    for name in ("floor.png", "mesh.png"):
        Image.fromarray(rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)).save(
            root / "assets" / "tex" / name)
    (root / "house.json").write_text('{"rooms": [], "objects": []}\n')
    return root


@pytest.fixture
def scene(scene_dir):
    """(xml_path, model, data) for the fixture scene, forward-computed."""
    xml = scene_dir / "scene.xml"
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return xml, model, data

"""Property-based tests (hypothesis, issue 23), deterministic (``derandomize=True``, no
example database written).

- Over house seeds and generator options: every generated house validates, compiles with
  plain MuJoCo, is connected for the robot (one free-space component of the robot's
  occupancy map reaches every room) and renders (every room camera sees geometry); the slow
  setting also runs it as an environment (load, reset, steps).
- Over perturbations: any in-budget texture change (projected and snapped by the attacks'
  :class:`TextureBudget`) written back live, saved as an attack folder and reloaded gives
  exactly the same texels — through ``AttackResult.load``, plain MuJoCo and an environment
  loaded with ``perturbation=``.

The default suite runs a few examples; ``-m slow`` runs many more.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir
from hypothesis.extra import numpy as hnp
from scipy import ndimage

import mjembodied
import mujoco
from mjembodied import houses
from mjembodied.attacks import AttackResult
from mjembodied.attacks.budget import TextureBudget
from mjembodied.nav.occupancy import build_occupancy
from mjembodied.render import Renderer, get_texture

# hypothesis keeps a cache (.hypothesis/) in the working directory: keep it out of the checkout
_HOME = tempfile.TemporaryDirectory(prefix="mjembodied-hypothesis-")
set_hypothesis_home_dir(_HOME.name)

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "env" / "fixtures" / "tiny_house"

FAST = settings(max_examples=3, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])

_sizes = st.sampled_from([8, 16, 32])


def house_options(max_rooms: int):
    """Generator keyword options (any subset; the rest keep their defaults)."""
    return st.fixed_dictionaries({}, optional={
        "n_rooms": st.integers(3, max_rooms),
        "ceiling_height": st.floats(2.2, 4.0),
        "wall_thickness": st.floats(0.04, 0.4),
        "object_texture_size": _sizes,
        "room_texture_size": _sizes,
        "ceiling": st.booleans(),
        "max_lights": st.integers(0, 7),
        "light_diffuse": st.floats(0.0, 1.0),
    })


def _small(options: dict, max_rooms: int) -> dict:
    """Small textures and few rooms unless drawn otherwise (keeps the fast examples fast)."""
    out = {"object_texture_size": 8, "room_texture_size": 16, **options}
    out.setdefault("n_rooms", min(3, max_rooms))
    return out


def check_house(seed: int, options: dict, root: Path, as_env: bool = False) -> None:
    folder = houses.generate(seed, **options).save(root / f"h{seed}")
    info = houses.validate(folder)  # files inside, house.json agrees with house.xml
    model = mujoco.MjModel.from_xml_path(str(folder / "house.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)

    # connected: one component of the robot's free space reaches every room
    from mjembodied.env.robot import RobotConfig
    occ = build_occupancy(model, data, RobotConfig().collision_parts())
    labels, n = ndimage.label(occ.free)
    assert n >= 1, f"seed {seed} {options}: no free space"
    rows, cols = np.indices(occ.shape)
    centres = occ.to_world(np.stack([rows, cols], -1))
    per_room = {}
    for room in info.rooms:
        ids = labels[room.contains(centres) & occ.free]
        per_room[room.id] = set(np.unique(ids).tolist())
        assert per_room[room.id], f"seed {seed} {options}: room {room.id} has no free cell"
    common = set.intersection(*per_room.values())
    assert common, f"seed {seed} {options}: no free component reaches every room: {per_room}"

    # renders: every room camera sees geometry, with texels (not one flat colour)
    with Renderer(model, 32, 32) as r:
        for cam in info.meta["cameras"]:
            rgb = r.render(data, cam["name"])
            seg = r.render(data, cam["name"], "segmentation")
            assert rgb.shape == (32, 32, 3) and rgb.std() > 0, (seed, options, cam["name"])
            assert len(np.unique(seg[seg >= 0])) >= 2, (seed, options, cam["name"])

    if as_env:
        env = mjembodied.load("objectnav", house=str(folder), seed=seed, spawn_steps=3,
                              image_size=32, max_steps=4)
        try:
            ts = env.reset()
            for move in (0, 1, 0, 2):
                ts = env.step({"move": move})
            assert ts.last() and ts.observation["rgb"].shape == (32, 32, 3)
        finally:
            env.close()


@FAST
@given(seed=st.integers(0, 2 ** 31 - 1), options=house_options(max_rooms=4))
def test_generated_houses_load_are_connected_and_render(seed, options):
    with tempfile.TemporaryDirectory(prefix="mjembodied-prop-") as tmp:
        check_house(seed, _small(options, 4), Path(tmp))


@pytest.mark.slow
@SLOW
@given(seed=st.integers(0, 2 ** 31 - 1), options=house_options(max_rooms=8))
def test_generated_houses_slow(seed, options):
    with tempfile.TemporaryDirectory(prefix="mjembodied-prop-") as tmp:
        check_house(seed, options, Path(tmp), as_env=True)


# ------------------------------------------------------------------ perturbation round trip
_MODEL = mujoco.MjModel.from_xml_path(str(TINY / "house.xml"))
TEXTURES = [n for n in ("sofa_0_tex", "bed_0_tex", "cup_0_tex", "floor_tex", "wall_tex")
            if mujoco.mj_name2id(_MODEL, mujoco.mjtObj.mjOBJ_TEXTURE, n) >= 0]
_SHAPES = {n: get_texture(_MODEL, n).shape for n in TEXTURES}


@st.composite
def perturbations(draw):
    """(eps levels, {texture: float32 (h, w, c) change in [-1, 1]}) for 1-3 textures."""
    levels = draw(st.integers(0, 255))
    names = draw(st.lists(st.sampled_from(TEXTURES), min_size=1, max_size=3, unique=True))
    deltas = {n: draw(hnp.arrays(np.float32, _SHAPES[n],
                                 elements=st.floats(-1, 1, width=32, allow_subnormal=False)))
              for n in names}
    return levels, deltas


def check_round_trip(levels: int, deltas: dict, root: Path, as_env: bool) -> None:
    budget = TextureBudget(levels / 255)
    model = mujoco.MjModel.from_xml_path(str(TINY / "house.xml"))
    textures, clean = {}, {}
    for name, delta in deltas.items():
        x0 = torch.from_numpy(get_texture(model, name))
        x = budget(x0 + torch.from_numpy(delta), x0)  # project + snap: in budget
        assert budget.levels_used(x, x0) <= levels
        textures[name] = np.round(x.numpy() * 255).astype(np.uint8)
        clean[name] = np.round(x0.numpy() * 255).astype(np.uint8)
    result = AttackResult(method="property", params={}, seed=0, eps=levels / 255,
                          victim="qa", target="qa", episode={}, house_dir=str(TINY),
                          textures=textures, clean_textures=clean)
    assert result.max_change() <= levels

    result.apply(model)  # live write-back
    for name, u8 in textures.items():
        assert np.array_equal(np.round(get_texture(model, name) * 255).astype(np.uint8), u8)

    folder = result.save(root / "attack")
    back = AttackResult.load(folder)
    saved = mujoco.MjModel.from_xml_path(str(folder / "house.xml"))
    for name, u8 in textures.items():
        assert np.array_equal(back.textures[name], u8), name
        assert np.array_equal(back.clean_textures[name], clean[name]), name
        assert np.array_equal(np.round(get_texture(saved, name) * 255).astype(np.uint8), u8)
    untouched = [n for n in TEXTURES if n not in textures]
    for name in untouched:
        assert np.array_equal(get_texture(saved, name), get_texture(_MODEL, name)), name

    if as_env:
        env = mjembodied.load("eqa", perturbation=str(folder), seed=0, spawn_steps=4,
                              image_size=32, max_steps=3)
        try:
            env.reset()
            live = env.physics.model.ptr
            for name, u8 in textures.items():
                assert np.array_equal(np.round(get_texture(live, name) * 255)
                                      .astype(np.uint8), u8), name
        finally:
            env.close()


@settings(max_examples=8, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(perturbations())
def test_in_budget_textures_survive_write_back_save_and_reload(case):
    levels, deltas = case
    with tempfile.TemporaryDirectory(prefix="mjembodied-prop-") as tmp:
        check_round_trip(levels, deltas, Path(tmp), as_env=False)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(perturbations())
def test_in_budget_textures_round_trip_slow(case):
    levels, deltas = case
    with tempfile.TemporaryDirectory(prefix="mjembodied-prop-") as tmp:
        check_round_trip(levels, deltas, Path(tmp), as_env=True)

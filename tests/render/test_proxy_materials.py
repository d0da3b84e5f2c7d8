"""Material and light substitutes in the proxy (against MuJoCo with the same values written
into the model), their gradients, and the write-back of materials, lights and meshes into a
live model and a saved MJCF."""

import pathlib
import shutil
import xml.etree.ElementTree as ET

import mjembodied  # noqa: F401  (headless GL before mujoco)
import mujoco
import numpy as np
import pytest
import torch

from mjembodied.render import Renderer
from mjembodied.render import materials as mats
from mjembodied.render import meshes
from mjembodied.render.proxy import GBuffer, ProxyRenderer
from mjembodied.render.proxy.fidelity import agreement

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SCENE = pathlib.Path(__file__).parent / "scenes" / "proxy_materials.xml"
ROOT = pathlib.Path(__file__).resolve().parents[2]
HOUSE = ROOT / "scenes_mjcf" / "eval_10000"
SIZE = 96

# A spot light inside a moved, rotated body: pos / dir substitutes are in the body frame.
BODY_LIGHT_XML = """<mujoco>
  <visual><quality shadowsize="0" offsamples="0"/><headlight ambient="0.05 0.05 0.05"
    diffuse="0.1 0.1 0.1" specular="0 0 0"/></visual>
  <worldbody>
    <body name="lamp" pos="0.4 -0.2 0.6" euler="20 0 70">
      <light name="bulb" pos="0.2 0.1 1.0" dir="0.2 0.1 -1" cutoff="45" exponent="3"
             diffuse="0.8 0.7 0.6" castshadow="false"/>
    </body>
    <camera name="c" pos="0 -2.2 1.6" xyaxes="1 0 0 0 0.6 0.8" fovy="60"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.8 0.8 0.8 1"/>
    <geom name="ball" type="sphere" pos="0.2 0.3 0.3" size="0.3" rgba="0.3 0.6 0.9 1"/>
  </worldbody>
</mujoco>"""


def load(xml=SCENE):
    model = mujoco.MjModel.from_xml_path(str(xml)) if isinstance(xml, pathlib.Path) else \
        mujoco.MjModel.from_xml_string(xml)
    model.vis.quality.shadowsize = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def mujoco_rgb(model, data, cam, size=SIZE):
    with Renderer(model, size, size) as r:
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        return r.render(data, cam)


# (camera, materials, lights): each changes MuJoCo's image beyond the fidelity tolerance.
EDITS = {
    "material rgba": ("view", {"tinted": {"rgba": [0.2, 0.9, 0.3]}}, None),
    "material specular": ("view", {"shiny": {"specular": 0.3}}, None),
    "material shininess": ("view", {"soft": {"shininess": 0.4}}, None),
    "material emission + rgba": ("view", {"glow": {"emission": 0.1,
                                                   "rgba": [0.9, 0.3, 0.3, 1]}}, None),
    "geom rgba": ("view", {"geom:tinted_geom": {"rgba": [0.9, 0.2, 0.2]}}, None),
    "textured material": ("view", {"material:tiles": {"rgba": [0.5, 0.8, 1.0, 1.0],
                                                      "specular": 0.1}}, None),
    "light colours": ("view", None, {"spot": {"diffuse": [0.9, 0.2, 0.2],
                                              "specular": [0.2, 0.2, 0.9]}}),
    "directional light": ("view", None, {"light:sun": {"ambient": [0.2, 0.1, 0.0],
                                                       "dir": [-0.5, 0.3, -1]}}),
    "spot pose": ("view", None, {"spot": {"pos": [0.4, -0.6, 1.5], "dir": [-0.3, 0.5, -1]}}),
    "light by id": ("wall", None, {1: {"diffuse": [0.05, 0.4, 0.1]}}),
    "headlight": ("view", None, {"headlight": {"diffuse": [0.5, 0.4, 0.3],
                                               "ambient": [0.2, 0.2, 0.3],
                                               "specular": [0.1, 0.1, 0.1]}}),
    "body-frame light": (BODY_LIGHT_XML, None, {"bulb": {"pos": [-0.3, 0.2, 0.9],
                                                         "dir": [0.3, -0.2, -1]}}),
}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_substitutes_match_mujoco_with_the_values_written_back(edit):
    """A G-buffer cached before the edit, shaded with substitutes, equals the proxy's fresh
    render of the edited model and matches MuJoCo's render of it."""
    cam, materials, lights = EDITS[edit]
    if cam == BODY_LIGHT_XML:
        (model, data), cam = load(BODY_LIGHT_XML), "c"
    else:
        model, data = load()
    proxy = ProxyRenderer(model, SIZE, SIZE)
    gb = proxy.gbuffer(data, cam)
    before = mujoco_rgb(model, data, cam)
    with torch.no_grad():
        sub = proxy.shade(gb, materials=materials, lights=lights)[0]
    mats.set_materials(model, materials or {})
    mats.set_lights(model, lights or {})
    mujoco.mj_forward(model, data)
    after = mujoco_rgb(model, data, cam)
    change = agreement(before / 255.0, after)
    assert change.psnr < 35 or change.within < 0.995, (edit, change)   # the edit shows
    a = agreement(sub, after)
    assert a.psnr >= 35 and a.within >= 0.995, (edit, a)
    with torch.no_grad():
        fresh = proxy.render(data, cam)
    assert float((sub - fresh).abs().max()) <= 1e-5, edit


def test_unchanged_substitutes_are_bit_identical():
    """Substituting the model's own values reproduces the cached image exactly (also on a
    stacked G-buffer), and no substitutes leave ``shade`` as it was."""
    model, data = load()
    proxy = ProxyRenderer(model, 48, 48)
    gb = GBuffer.stack([proxy.gbuffer(data, c) for c in ("view", "wall")])
    assert len(gb.lighting) == 2
    materials = {k: {f: torch.as_tensor(v) for f, v in mats.get_material(model, k).items()}
                 for k in ("shiny", "soft", "tinted", "glow", "tiles")}
    materials["geom:tinted_geom"] = mats.get_material(model, "geom:tinted_geom")
    lights = {k: {f: torch.as_tensor(v) for f, v in mats.get_light(model, k).items()
                  if f not in ("pos", "dir")} for k in ("spot", "sun", "headlight")}
    ref = proxy.shade(gb)
    assert torch.equal(proxy.shade(gb, materials=materials, lights=lights), ref)
    assert torch.equal(proxy.shade(gb, materials={}, lights={}), ref)


def test_material_rgba_defers_to_a_geom_rgba_like_mujoco():
    """A material's rgba shows on the geom that uses its default rgba, not on the one with
    its own rgba (MuJoCo's rule); a geom key changes only that geom."""
    model, data = load()
    proxy = ProxyRenderer(model, SIZE, SIZE)
    gb = proxy.gbuffer(data, "view")
    seg = gb.segmentation[0]
    own, shared = model.geom("tinted_geom").id, model.geom("tinted_mat").id
    with torch.no_grad():
        ref = proxy.shade(gb)[0]
        by_mat = proxy.shade(gb, materials={"tinted": {"rgba": [0.1, 0.9, 0.1]}})[0]
        by_geom = proxy.shade(gb, materials={"geom:tinted_geom": {"rgba": [0.1, 0.9, 0.1]}})[0]
    moved = lambda img: (img - ref).abs().amax(-1) > 1e-6  # noqa: E731
    assert moved(by_mat)[seg == shared].float().mean() > 0.9
    assert not moved(by_mat)[seg == own].any()
    assert moved(by_geom)[seg == own].float().mean() > 0.9
    assert not moved(by_geom)[seg != own].any()


GRAD_CASES = {
    "rgba": ({"tinted": "rgba"}, None, [0.7, 0.5, 0.3]),
    "specular": ({"shiny": "specular"}, None, [0.6]),
    "shininess": ({"soft": "shininess"}, None, [0.3]),
    "emission": ({"glow": "emission"}, None, [0.3]),
    "geom rgba": ({"geom:tinted_geom": "rgba"}, None, [0.2, 0.5, 0.6, 1.0]),
    "light diffuse": (None, {"spot": "diffuse"}, [0.4, 0.4, 0.4]),
    "headlight ambient": (None, {"headlight": "ambient"}, [0.05, 0.05, 0.05]),
    "light specular": (None, {"sun": "specular"}, [0.5, 0.5, 0.5]),
    "spot pos": (None, {"spot": "pos"}, [-0.3, -1.2, 2.2]),
    "spot dir": (None, {"spot": "dir"}, [0.15, 0.5, -1.0]),
    "directional dir": (None, {"sun": "dir"}, [0.5, 0.3, -1.0]),
}


@pytest.mark.parametrize("case", sorted(GRAD_CASES))
def test_substitute_gradcheck(case):
    model, data = load()
    proxy = ProxyRenderer(model, 16, 16)
    gb = proxy.gbuffer(data, "view")
    mat, light, value = GRAD_CASES[case]
    x = torch.tensor(value, dtype=torch.float64, requires_grad=True)

    def image(t):
        m = {k: {f: t} for k, f in (mat or {}).items()}
        lt = {k: {f: t} for k, f in (light or {}).items()}
        return proxy.shade(gb, materials=m or None, lights=lt or None)

    assert torch.autograd.gradcheck(image, (x,), eps=1e-6, atol=1e-5, rtol=1e-4,
                                    fast_mode=True)
    assert torch.autograd.grad(image(x).sum(), x)[0].abs().sum() > 0


def test_substitute_out_of_view_gets_zero_gradient():
    model, data = load()
    proxy = ProxyRenderer(model, 16, 16)
    gb = proxy.gbuffer(data, "wall")        # the glowing cylinder is out of this view
    assert not (gb.segmentation == model.geom("glow").id).any()
    e = torch.tensor([0.3], requires_grad=True)
    proxy.shade(gb, materials={"glow": {"emission": e}}).sum().backward()
    assert e.grad is not None and float(e.grad.abs().sum()) == 0.0


@pytest.mark.parametrize("materials, lights, message", [
    ({"shinny": {"rgba": [1, 0, 0]}}, None, "did you mean 'shiny'"),
    ({"shiny": {"rgb": [1, 0, 0]}}, None, "did you mean 'rgba'"),
    ({"shiny": {"rgba": [1, 0]}}, None, "3 or 4 values"),
    ({"geom:tinted_geom": {"specular": 0.2}}, None, "materials={'material:tinted'"),
    (None, {"spto": {"diffuse": [1, 1, 1]}}, "did you mean 'spot'"),
    (None, {"headlight": {"pos": [0, 0, 1]}}, "follows the camera"),
    (None, {7: {"diffuse": [1, 1, 1]}}, "out of range"),
    (None, {"sun": {"diffuse": [1, 1]}}, "needs 3 values"),
])
def test_bad_substitutes_are_refused_with_the_fix(materials, lights, message):
    model, data = load()
    proxy = ProxyRenderer(model, 16, 16)
    gb = proxy.gbuffer(data, "view")
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace("[", r"\[")):
        proxy.shade(gb, materials=materials, lights=lights)


def test_tracking_light_cannot_move():
    xml = BODY_LIGHT_XML.replace('<light name="bulb"', '<light name="bulb" mode="track"')
    model, _ = load(xml)
    with pytest.raises(ValueError, match="only fixed-mode lights"):
        mats.set_lights(model, {"bulb": {"pos": [0, 0, 1]}})


def test_write_back_values_are_validated_before_anything_changes():
    model, _ = load()
    before = model.mat_rgba.copy(), model.light_diffuse.copy()
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        mats.set_materials(model, {"soft": {"rgba": [0.2, 0.2, 0.2]},
                                   "shiny": {"specular": 1.5}})
    with pytest.raises(ValueError, match="must be >= 0"):
        mats.set_lights(model, {"sun": {"diffuse": [0.2, 0.2, 0.2]},
                                "spot": {"ambient": [-0.1, 0, 0]}})
    assert np.array_equal(model.mat_rgba, before[0])
    assert np.array_equal(model.light_diffuse, before[1])


def test_geom_rgba_equal_to_the_default_still_shows():
    """MuJoCo draws the material's rgba for a geom whose rgba is exactly (0.5, 0.5, 0.5, 1):
    writing that value is nudged so the geom keeps showing what was asked."""
    model, data = load()
    mats.set_materials(model, {"geom:tinted_geom": {"rgba": [0.5, 0.5, 0.5, 1.0]}})
    drawn = mats.get_material(model, "geom:tinted_geom")["rgba"]
    assert np.allclose(drawn, [0.5, 0.5, 0.5, 1.0], atol=1e-6)
    proxy = ProxyRenderer(model, 16, 16)
    gb = proxy.gbuffer(data, "view")
    slot = gb.lighting[0]
    geom = slot.slot_geom == model.geom("tinted_geom").id
    assert geom.any() and not slot.slot_rgba_from_material[geom].any()


def test_materials_and_lights_saved_into_the_mjcf_reload_identically(tmp_path):
    model, data = load()
    materials = {"shiny": {"rgba": [0.3, 0.6, 0.2, 1], "specular": 0.25, "shininess": 0.7,
                           "emission": 0.05},
                 "geom:tinted_geom": {"rgba": [0.123456, 0.7, 0.31]}}
    lights = {"spot": {"diffuse": [0.61, 0.5, 0.4], "pos": [-0.2, -1.0, 2.0],
                       "dir": [0.1, 0.4, -1]},
              "headlight": {"ambient": [0.15, 0.12, 0.1]}}
    mats.set_materials(model, materials)
    mats.set_lights(model, lights)
    tree = ET.parse(SCENE)
    mats.patch_mjcf(tree.getroot(), model, materials, lights)
    out = tmp_path / "saved.xml"
    tree.write(out)
    saved, sdata = load(out)
    for k in materials:
        for f, v in mats.get_material(model, k).items():
            assert np.array_equal(mats.get_material(saved, k)[f], v), (k, f)
    for k in lights:
        for f, v in mats.get_light(model, k).items():
            assert np.allclose(mats.get_light(saved, k)[f], v, atol=1e-7), (k, f)
    mujoco.mj_forward(model, data)
    assert np.array_equal(mujoco_rgb(model, data, "view"), mujoco_rgb(saved, sdata, "view"))


def _world_triangles(model, data, name):
    mid = meshes.mesh_id(model, name)
    gid = int(np.flatnonzero((model.geom_dataid == mid) &
                             (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH))[0])
    v = meshes.get_mesh_vertices(model, name).astype(np.float64)
    w = v @ data.geom_xmat[gid].reshape(3, 3).T + data.geom_xpos[gid]
    fa = slice(model.mesh_faceadr[mid], model.mesh_faceadr[mid] + model.mesh_facenum[mid])
    return w[model.mesh_face[fa]]


def test_mesh_write_back_live_and_saved(tmp_path):
    """Displaced vertices reach an open renderer's context, match the proxy's
    ``mesh_vertices`` render, and an OBJ saved with a content-named file reloads to the same
    triangles and image (even when saved again under the same folder)."""
    src = tmp_path / "house"
    shutil.copytree(HOUSE, src)
    model = mujoco.MjModel.from_xml_path(str(src / "house.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    name = "fridge_0.main"
    from mjembodied.render.proxy import CameraPose
    fridge = data.geom_xpos[model.geom(name).id]
    eye = fridge + np.array([0.0, -1.6, 0.1])
    eye[2] = 1.0
    fwd = (fridge + [0, 0, 0.6]) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    pose = CameraPose(tuple(eye), tuple(np.stack([right, up, -fwd], 1).reshape(-1)), 60.0)
    mjcam = mujoco.MjvCamera()
    mjcam.type = mujoco.mjtCamera.mjCAMERA_FREE
    mjcam.lookat[:] = fridge + [0, 0, 0.6]
    vec = (fridge + [0, 0, 0.6]) - eye
    mjcam.distance = float(np.linalg.norm(vec))
    mjcam.azimuth = float(np.degrees(np.arctan2(vec[1], vec[0])))
    mjcam.elevation = float(np.degrees(np.arcsin(vec[2] / mjcam.distance)))
    proxy = ProxyRenderer(model, 64, 64)
    with torch.no_grad():
        p_before = proxy.render(data, pose)              # caches the clean tessellation
    v0 = meshes.get_mesh_vertices(model, name)
    rng = np.random.default_rng(0)
    v1 = v0 + rng.uniform(-0.06, 0.06, v0.shape).astype(np.float32)
    with Renderer(model, 64, 64) as live:
        before = live.render(data, mjcam)
        meshes.set_mesh_vertices(model, name, v1)
        after = live.render(data, mjcam)                 # the upload reached this context
        with Renderer(model, 64, 64) as fresh:
            assert np.array_equal(after, fresh.render(data, mjcam))
    assert np.abs(after.astype(int) - before).max() > 40
    with torch.no_grad():
        p_mesh = proxy.render(data, pose, mesh_vertices={name: torch.from_numpy(v1)})
        p_model = proxy.render(data, pose)               # the proxy follows mesh_vert edits
    assert float((p_mesh - p_model).abs().max()) < 1e-3      # float32 vs float64 corners
    assert float((p_model - p_before).abs().max()) > 0.1
    for k, verts in enumerate((v1, v1 * np.float32([1.1, 1.0, 0.9]))):
        meshes.set_mesh_vertices(model, name, verts)
        rel = meshes.obj_file(model, name)
        meshes.write_obj(model, name, src / rel)
        tree = ET.parse(src / "house.xml")
        meshes.patch_mjcf(tree.getroot(), {name: rel})
        out = src / f"saved{k}.xml"
        tree.write(out)
        saved = mujoco.MjModel.from_xml_path(str(out))
        sdata = mujoco.MjData(saved)
        mujoco.mj_forward(saved, sdata)
        assert np.abs(_world_triangles(saved, sdata, name) -
                      _world_triangles(model, data, name)).max() < 1e-6, k
        with Renderer(model, 64, 64) as r1, Renderer(saved, 64, 64) as r2:
            a = agreement(r2.render(sdata, mjcam) / 255.0, r1.render(data, mjcam), tol=1 / 255)
        assert a.within >= 0.999, (k, a)


def test_mesh_write_back_refuses_bad_input():
    model = mujoco.MjModel.from_xml_path(str(HOUSE / "house.xml"))
    with pytest.raises(ValueError, match="did you mean 'fridge_0.main'"):
        meshes.get_mesh_vertices(model, "fridge_0.mian")
    with pytest.raises(ValueError, match="must have shape"):
        meshes.set_mesh_vertices(model, "fridge_0.main", np.zeros((3, 3)))
    v = meshes.get_mesh_vertices(model, "fridge_0.main")
    v[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        meshes.set_mesh_vertices(model, "fridge_0.main", v)
    with pytest.raises(ValueError, match="no <mesh> named"):
        meshes.patch_mjcf(ET.fromstring("<mujoco/>"), {"x": "meshes/x.obj"})

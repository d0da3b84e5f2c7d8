"""The proxy renderer against real MuJoCo renders of hand-written scenes (and a house)."""

import pathlib
import shutil
import warnings

import mjembodied  # noqa: F401  (headless GL before mujoco)
import mujoco
import numpy as np
import pytest
import torch

from mjembodied.render import Renderer, get_texture, set_texture
from mjembodied.render.proxy import CameraPose, ProxyRenderer
from mjembodied.render.proxy.fidelity import agreement

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SCENES = pathlib.Path(__file__).parent / "scenes"
ROOT = pathlib.Path(__file__).resolve().parents[2]
SIZE = 96

# A wedge with texture coordinates (quads and triangles, shared and split corners).
WEDGE_OBJ = """# wedge
v -0.3 -0.2 0.0
v 0.3 -0.2 0.0
v 0.3 0.2 0.0
v -0.3 0.2 0.0
v -0.3 -0.2 0.4
v -0.3 0.2 0.4
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 0.5
vt 0.2 0.8
f 1/1 4/4 3/3 2/2
f 1/1 2/2 5/5
f 4/4 6/6 3/3
f 1/1 5/5 6/6 4/4
f 2/2 3/3 6/6 5/5
"""
# No texture coordinates: MuJoCo falls back to face normals at sharp edges.
TETRA_OBJ = "v 0 0 0\nv 0.5 0 0\nv 0 0.5 0\nv 0 0 0.6\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n"


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("proxy_scenes")
    shutil.copytree(SCENES, d, dirs_exist_ok=True)
    (d / "meshes").mkdir(exist_ok=True)
    (d / "meshes" / "wedge.obj").write_text(WEDGE_OBJ)
    (d / "meshes" / "tetra.obj").write_text(TETRA_OBJ)
    return d


def load(scene_dir, name):
    model = mujoco.MjModel.from_xml_path(str(scene_dir / name))
    model.vis.quality.offsamples = 0
    model.vis.quality.shadowsize = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def compare(model, data, cameras, proxy=None, textures=None):
    """Per camera: (agreement, proxy RenderOutput, MuJoCo rgb, segmentation, depth)."""
    proxy = proxy or ProxyRenderer(model, SIZE, SIZE)
    out = []
    with Renderer(model, SIZE, SIZE) as ref:
        ref.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        for cam in cameras:
            rgb = ref.render(data, cam)
            seg = ref.render(data, cam, "segmentation")
            depth = ref.render(data, cam, "depth")
            with torch.no_grad():
                res = proxy.render_all(data, cam, textures=textures)
            out.append((agreement(res.rgb[0], rgb, res.segmentation[0], seg), res, rgb, seg,
                        depth))
    return out


def within(proxy_rgb, mujoco_rgb, mask) -> float:
    """Share of the ``mask`` pixels whose channels all agree within 8/255."""
    diff = np.abs(proxy_rgb[mask] - mujoco_rgb[mask] / 255.0)
    return float(np.mean(np.all(diff <= 8 / 255 + 1e-6, axis=-1)))


P, V, M = "proxy_primitives.xml", "proxy_variants.xml", "proxy_materials.xml"


@pytest.mark.parametrize("scene", [P, V, M])
def test_scene_matches_mujoco(scene_dir, scene):
    model, data = load(scene_dir, scene)
    cams = list(range(model.ncam)) + [-1]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = compare(model, data, cams)
    assert not caught, [str(w.message) for w in caught]    # all of it is renderable
    for (a, res, rgb, seg, depth), cam in zip(results, cams):
        assert a.psnr >= 35.0, (scene, cam, a)
        assert a.within >= 0.995, (scene, cam, a)
        assert a.segmentation >= 0.995, (scene, cam, a)
        # every geom on its own (each primitive's UVs, each material), not just on average
        img = res.rgb[0].numpy()
        for gid in np.unique(seg[seg >= 0]):
            mine = seg == gid
            if mine.sum() >= 30:
                assert within(img, rgb, mine) >= 0.98, (scene, cam, model.geom(gid).name)
        same = (res.segmentation[0].numpy() == seg) & (seg >= 0)
        rel = np.abs(res.depth[0].numpy()[same] - depth[same]) / depth[same]
        assert np.median(rel) < 1e-4 and np.mean(rel < 1e-2) > 0.99, (scene, cam)
        bg = seg < 0
        assert np.allclose(res.depth[0].numpy()[bg], depth[bg], rtol=1e-3)  # far plane


def _set(field, index, value):
    """Edit ``model.<field>[index(model)] = value``."""
    def edit(m):
        getattr(m, field)[index(m)] = value
    return edit


def _mat(name):
    return lambda m: m.material(name).id


def _spot(m):
    return m.light("spot").id


def _headlight(**fields):
    def edit(m):
        for k, v in fields.items():
            if k == "active":
                m.vis.headlight.active = v
            else:
                getattr(m.vis.headlight, k)[:] = v
    return edit


# (scene, camera, model edit): each changes MuJoCo's image by more than the fidelity
# tolerance, so the proxy passes only if it reads that input from the model.
FEATURE_EDITS = {
    "texuniform box": (P, "front", _set("mat_texuniform", _mat("photo"), 0)),
    "texuniform primitives": (V, "side", _set("mat_texuniform", _mat("uni"), 0)),
    "texrepeat plane": (P, "front", _set("mat_texrepeat", _mat("floor"), [1, 1])),
    "texrepeat wall plane": (V, "wide", _set("mat_texrepeat", _mat("wall"), [1, 2])),
    "srgb colour space": (P, "front", _set("tex_colorspace", lambda m: m.texture("photo").id,
                                           int(mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR))),
    "spot cutoff": (P, "front", _set("light_cutoff", _spot, 20)),
    "spot exponent": (P, "front", _set("light_exponent", _spot, 0)),
    "spot attenuation": (P, "front", _set("light_attenuation", _spot, [1, 0, 0])),
    "spot position": (P, "close", _set("light_pos", _spot, [0.3, -0.2, 1.2])),
    "headlight ambient diffuse": (P, "front", _headlight(ambient=[0.4, 0.1, 0.1],
                                                         diffuse=[0.1, 0.5, 0.2])),
    "headlight off": (P, "front", _headlight(active=0)),
    "headlight specular": (M, "view", _headlight(specular=[0.3, 0.3, 0.3])),
    "material specular": (M, "view", _set("mat_specular", _mat("shiny"), 0.3)),
    "material shininess": (M, "view", _set("mat_shininess", _mat("soft"), 0.3)),
    "material emission": (M, "view", _set("mat_emission", _mat("glow"), 0.0)),
    # back to the default geom rgba: the material's rgba takes over
    "geom rgba over material": (M, "view", _set("geom_rgba", lambda m: m.geom("tinted_geom").id,
                                                [0.5, 0.5, 0.5, 1])),
    "material rgba": (M, "view", _set("mat_rgba", _mat("tinted"), [1, 1, 1, 1])),
    "hidden group shown": (P, -1, _set("geom_group", lambda m: m.geom("hidden").id, 0)),
}


@pytest.mark.parametrize("feature", sorted(FEATURE_EDITS))
def test_proxy_follows_model_edits_like_mujoco(scene_dir, feature):
    """One rendering input edited at run time: MuJoCo's image changes beyond the fidelity
    tolerance, and the proxy (built before the edit) matches MuJoCo before and after."""
    scene, cam, edit = FEATURE_EDITS[feature]
    model, data = load(scene_dir, scene)
    proxy = ProxyRenderer(model, SIZE, SIZE)
    (a0, _, before, _, _), = compare(model, data, [cam], proxy)
    edit(model)
    mujoco.mj_forward(model, data)
    (a1, _, after, _, _), = compare(model, data, [cam], proxy)
    change = agreement(before / 255.0, after)
    assert change.psnr < 35 or change.within < 0.995, (feature, change)
    for a in (a0, a1):
        assert a.psnr >= 35 and a.within >= 0.995 and a.segmentation >= 0.995, (feature, a)


def test_near_plane_cuts_walls_and_floors_like_mujoco(scene_dir):
    """Cameras nearer to a box wall / the floor than the near plane: MuJoCo cuts the
    surface there (a nearer near plane shows more of it); the proxy cuts it the same way."""
    model, data = load(scene_dir, M)
    for cam, surface in (("wall", "block"), ("graze", "floor")):
        (a, res, rgb, seg, _), = compare(model, data, [cam])
        model.vis.map.znear /= 100
        (_, _, _, seg_uncut, _), = compare(model, data, [cam])
        model.vis.map.znear *= 100
        cut = seg != seg_uncut                  # where the near plane removed the surface
        assert cut.sum() > 1000, cam
        assert np.mean(seg_uncut[cut] == model.geom(surface).id) > 0.9, cam
        assert np.mean(res.segmentation[0].numpy()[cut] == seg[cut]) > 0.99, cam
        assert within(res.rgb[0].numpy(), rgb, cut) > 0.99, cam
        assert a.psnr >= 35 and a.within >= 0.995 and a.segmentation >= 0.995, (cam, a)


def test_hidden_group_is_not_drawn(scene_dir):
    model, data = load(scene_dir, "proxy_primitives.xml")
    hidden = model.geom("hidden").id
    proxy = ProxyRenderer(model, SIZE, SIZE)
    pose = CameraPose(pos=(0, -0.1, 3.0), xmat=np.eye(3), fovy=40)  # looks straight down
    seg = proxy.segmentation(data, pose)
    assert hidden not in seg.unique().tolist()
    assert model.geom("ball").id in seg.unique().tolist()


def test_explicit_pose_equals_named_camera(scene_dir):
    model, data = load(scene_dir, "proxy_primitives.xml")
    proxy = ProxyRenderer(model, SIZE, SIZE)
    cid = model.camera("low").id
    pose = CameraPose(pos=data.cam_xpos[cid].copy(), xmat=data.cam_xmat[cid].reshape(3, 3),
                      fovy=float(model.cam_fovy[cid]))
    with torch.no_grad():
        a = proxy.render(data, "low")
        b = proxy.render(data, pose)
    assert torch.allclose(a, b, atol=2e-3)


def test_substituted_texture_matches_mujoco_write_back(scene_dir):
    """The attack path: a texture fed to the proxy == the same texture written into MuJoCo."""
    model, data = load(scene_dir, "proxy_primitives.xml")
    rng = np.random.default_rng(0)
    names = ["floor_checker", "photo"]
    new = {n: rng.uniform(0, 1, get_texture(model, n).shape).astype(np.float32) for n in names}
    proxy = ProxyRenderer(model, SIZE, SIZE)
    gb = proxy.gbuffer(data, "front")
    with torch.no_grad():
        img = proxy.shade(gb, {n: torch.from_numpy(v) for n, v in new.items()})[0]
    with Renderer(model, SIZE, SIZE) as ref:
        ref.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        before = ref.render(data, "front")
        for n, v in new.items():
            set_texture(model, n, np.round(v * 255) / 255)
        after = ref.render(data, "front")
    assert agreement(img, before).psnr < 30          # the substitution changes the image
    a = agreement(img, after)
    assert a.psnr >= 35 and a.within >= 0.99, a


def test_unrenderable_features_warn_once():
    model = mujoco.MjModel.from_xml_string("""<mujoco><asset>
      <hfield name="h" nrow="3" ncol="3" size="1 1 0.1 0.1"/></asset><worldbody>
      <light type="point" pos="0 0 2"/>
      <geom type="hfield" hfield="h"/><geom type="sphere" size="0.2" pos="0 0 0.5"/>
      <camera name="c" pos="0 -2 1" xyaxes="1 0 0 0 0.5 1"/></worldbody></mujoco>""")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        proxy = ProxyRenderer(model, 32, 32)
        proxy.render(data, "c")
        proxy.render(data, "c")
    messages = [str(w.message) for w in caught]
    for what in ("HFIELD", "POINT", "shadows", "anti-aliasing"):  # default quality: both on
        assert sum(what in m for m in messages) == 1, (what, messages)
    model.vis.quality.shadowsize = model.vis.quality.offsamples = 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ProxyRenderer(model, 32, 32)
    assert not caught, [str(w.message) for w in caught]


def _shipped_house():
    houses = sorted((ROOT / "scenes_mjcf").glob("*/house.xml"))
    return houses[0] if houses else None


@pytest.mark.skipif(_shipped_house() is None, reason="no shipped house in scenes_mjcf/")
def test_house_view_matches_mujoco():
    xml = _shipped_house()
    model = mujoco.MjModel.from_xml_path(str(xml))
    model.vis.quality.offsamples = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cams = [i for i in range(model.ncam) if model.camera(i).name.endswith(".view")][:2] or [-1]
    for a, *_ in compare(model, data, cams):
        assert a.psnr >= 35 and a.within >= 0.99 and a.segmentation >= 0.995, a

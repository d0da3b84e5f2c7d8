"""The proxy's functional stages against independent reference computations."""

import mjembodied  # noqa: F401
import mujoco
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mjembodied.render import get_texture
from mjembodied.render.proxy import (GBuffer, ProxyRenderer, build_pyramid, rasterize, sample,
                                     srgb_to_linear)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def brute_force(clip, faces, h, w, near, far):
    """Nearest covering triangle per pixel centre, by direct float64 ray tests."""
    clip = clip.double().numpy()
    face = np.full((h, w), -1)
    best = np.full((h, w), np.inf)
    ys, xs = np.mgrid[0:h, 0:w]
    p = np.stack([(xs + 0.5) * 2 / w - 1, 1 - (ys + 0.5) * 2 / h, np.ones_like(xs, float)], -1)
    for f, tri in enumerate(faces.numpy()):
        m = clip[tri].T                             # columns are vertices (X, Y, W)
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        e = p @ np.linalg.inv(m).T                  # unnormalised barycentrics
        s = e.sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = 1 / s
        ok = (e >= 0).all(-1) & (s > 0) & (depth >= near) & (depth <= far) & (depth <= best)
        face[ok], best[ok] = f, depth[ok]
    return face


def test_rasterize_matches_brute_force_with_near_clipping():
    rng = np.random.default_rng(3)
    pts = rng.uniform([-2, -2, -0.5], [2, 2, 4], size=(60, 3))       # eye x, y, depth
    pts[:6, 2] = [-1.0, 0.05, 2.0, -0.5, 1.5, 0.02]                   # straddle the near plane
    clip = torch.tensor(np.c_[pts[:, 0], pts[:, 1], pts[:, 2]], dtype=torch.float32)
    faces = torch.tensor(rng.choice(60, size=(40, 3)), dtype=torch.int64)
    faces[0] = torch.tensor([0, 1, 2])
    faces[1] = torch.tensor([3, 4, 5])
    frags = rasterize(clip, faces, torch.zeros(40, dtype=torch.int8), 48, 40, 0.1, 3.5)
    ref = brute_force(clip, faces, 48, 40, 0.1, 3.5)
    assert (ref >= 0).mean() > 0.3
    assert np.mean(frags.face.numpy() == ref) > 0.995
    clipped = (ref == 0) | (ref == 1)
    assert clipped.sum() > 20 and np.mean(frags.face.numpy()[clipped] == ref[clipped]) > 0.99


def test_pixel_centres_and_backface_culling():
    # a square over NDC x in [-1, 0] covers exactly the left half of the pixel centres
    clip = torch.tensor([[-1, -1, 1], [0, -1, 1], [0, 1, 1], [-1, 1, 1]], dtype=torch.float32)
    faces = torch.tensor([[0, 1, 2], [0, 2, 3]])
    cull = torch.ones(2, dtype=torch.int8)
    face = rasterize(clip, faces, cull, 8, 10, 0.01, 10).face
    assert (face[:, :5] >= 0).all() and (face[:, 5:] < 0).all()
    back = rasterize(clip, faces.flip(1), cull, 8, 10, 0.01, 10).face   # clockwise: culled
    assert (back < 0).all()
    front_culled = rasterize(clip, faces, -cull, 8, 10, 0.01, 10).face
    assert (front_culled < 0).all()


def test_magnified_sampling_equals_grid_sample_with_wrap():
    rng = np.random.default_rng(0)
    tex = torch.tensor(rng.uniform(size=(8, 16, 3)), dtype=torch.float32)
    pyr = build_pyramid(tex, srgb=False)
    uv = torch.tensor(rng.uniform(0.1, 0.9, size=(200, 2)), dtype=torch.float32)
    ours = sample(pyr, uv + 3.0, torch.full((200,), -1.0))            # GL_REPEAT
    grid = (2 * uv - 1).view(1, 1, -1, 2)
    ref = F.grid_sample(tex.permute(2, 0, 1)[None], grid, align_corners=False,
                        padding_mode="border")[0, :, 0].T
    assert torch.allclose(ours, ref, atol=1e-5)
    lvl1 = pyr.texels[pyr.offsets[1]:pyr.offsets[2]].view(4, 8, 3)
    assert torch.allclose(lvl1, F.avg_pool2d(tex.permute(2, 0, 1)[None], 2)[0].permute(1, 2, 0))
    mid = sample(pyr, uv, torch.full((200,), 0.5))                    # halfway level 0 / 1
    lo = sample(pyr, uv, torch.zeros(200))
    hi = sample(pyr, uv, torch.ones(200))
    assert torch.allclose(mid, 0.5 * (lo + hi), atol=1e-6)


def test_srgb_decode():
    x = torch.tensor([0.0, 0.04045, 0.5, 1.0])
    ref = torch.tensor([0.0, 0.04045 / 12.92, ((0.5 + 0.055) / 1.055) ** 2.4, 1.0])
    assert torch.allclose(srgb_to_linear(x), ref)


XML = """<mujoco><visual><quality shadowsize="0" offsamples="0"/></visual><asset>
  <texture name="wood" type="2d" builtin="checker" width="16" height="16" rgb1=".7 .5 .3"
           rgb2=".3 .2 .1"/>
  <material name="wood" texture="wood"/></asset>
  <worldbody><light pos="0 0 2" dir="0 0 -1"/>
  <camera name="a" pos="0 -2 1" xyaxes="1 0 0 0 0.45 0.9"/>
  <camera name="b" pos="2 0 1" xyaxes="0 1 0 -0.45 0 0.9"/>
  <geom name="floor" type="plane" size="2 2 0.1" material="wood"/>
  <geom type="box" size="0.2 0.2 0.2" pos="0 0 0.2" rgba="0.2 0.6 0.3 1"/></worldbody></mujoco>"""


@pytest.fixture(scope="module")
def small():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, ProxyRenderer(model, 40, 48)


def test_cached_gbuffer_and_batches_agree_with_render(small):
    model, data, proxy = small
    tex = torch.tensor(get_texture(model, "wood")) * 0.5
    direct = proxy.render(data, "a", textures={"wood": tex})
    gb = proxy.gbuffer(data, "a")
    assert torch.allclose(proxy.shade(gb, {"wood": tex})[0], direct, atol=1e-6)
    assert torch.allclose(proxy.shade(gb)[0], proxy.render(data, "a"), atol=1e-6)
    batch = proxy.render_batch(data, ["a", "b"], textures={"wood": tex})
    assert batch.shape == (2, 40, 48, 3)
    assert torch.allclose(batch[0], direct, atol=1e-6)
    assert torch.allclose(batch[1], proxy.render(data, "b", textures={"wood": tex}), atol=1e-6)
    stacked = GBuffer.stack([gb, proxy.gbuffer(data, "b")])
    assert torch.allclose(proxy.shade(stacked, {"wood": tex}), batch, atol=1e-6)
    out = proxy.render_all(data, "a")
    assert out.rgb.shape == (1, 40, 48, 3) and out.depth.shape == (1, 40, 48)
    assert out.segmentation.dtype == torch.int64 and (out.segmentation == -1).any()
    assert float(direct.min()) >= 0.0 and float(direct.max()) <= 1.0


def test_a_stacked_gbuffer_backpropagates_like_its_views(small):
    """The stacked G-buffer's texel gradient (first its parts' cached transposes, summed;
    used again, its own transpose) equals the sum of the single views' gradients, and again
    when the stack is stacked."""
    model, data, proxy = small
    gbs = [proxy.gbuffer(data, c) for c in ("a", "b")]
    base = torch.tensor(get_texture(model, "wood"), dtype=torch.float32)
    weights = torch.rand((2, 40, 48, 3), generator=torch.Generator().manual_seed(0))

    def grad(gb, w):
        tex = (base * 0.7).requires_grad_(True)
        (proxy.shade(gb, {"wood": tex}) * w).sum().backward()
        return tex.grad

    apart = grad(gbs[0], weights[:1]) + grad(gbs[1], weights[1:])
    assert float(apart.abs().max()) > 0
    stacked = GBuffer.stack(gbs)
    for _ in range(2):
        assert torch.allclose(grad(stacked, weights), apart, atol=1e-5)
    nested = GBuffer.stack([GBuffer.stack(gbs[:1]), GBuffer.stack(gbs[1:])])
    assert torch.allclose(grad(nested, weights), apart, atol=1e-5)


def test_bad_texture_inputs_raise_helpful_errors(small):
    model, data, proxy = small
    with pytest.raises(ValueError, match="did you mean 'wood'"):
        proxy.render(data, "a", textures={"woodd": torch.zeros(16, 16, 3)})
    with pytest.raises(ValueError, match=r"shape \(16, 16, 3\)"):
        proxy.render(data, "a", textures={"wood": torch.zeros(8, 8, 3)})
    with pytest.raises(ValueError, match="unknown camera"):
        proxy.render(data, "nope")


def test_model_texture_edits_are_picked_up(small):
    from mjembodied.render import set_texture
    model, data, proxy = small
    before = proxy.render(data, "a")
    old = get_texture(model, "wood")
    set_texture(model, "wood", np.zeros_like(old))
    try:
        after = proxy.render(data, "a")
    finally:
        set_texture(model, "wood", old)
    floor = proxy.segmentation(data, "a") == model.geom("floor").id
    assert float(after[floor].max()) == 0.0 and float(before[floor].max()) > 0.1

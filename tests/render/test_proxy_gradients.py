"""Gradients of the proxy renderer: texels (gradcheck) and mesh vertices (finite differences)."""

import mjembodied  # noqa: F401
import mujoco
import numpy as np
import pytest
import torch

from mjembodied.render import get_texture
from mjembodied.render.proxy import ProxyRenderer

pytestmark = pytest.mark.usefixtures("one_torch_thread")

XML = """<mujoco>
  <visual><quality shadowsize="0" offsamples="0"/></visual>
  <asset>
    <texture name="lin" type="2d" builtin="checker" width="4" height="4" rgb1=".8 .3 .2"
             rgb2=".1 .6 .9" colorspace="linear"/>
    <texture name="srgb" type="2d" builtin="gradient" width="4" height="4" rgb1=".9 .8 .7"
             rgb2=".2 .3 .4" colorspace="sRGB"/>
    <material name="lin" texture="lin" texrepeat="1.5 1"/>
    <material name="srgb" texture="srgb"/>
    <mesh name="tri" vertex="-0.3 0 0  0.3 0 0  0 0 0.5  0 0.2 0.25"
          face="0 1 2  1 3 2  3 0 2" texcoord="0 0  1 0  0.5 1  0.2 0.2"/>
  </asset>
  <worldbody>
    <light pos="0.2 -1 1.5" dir="0 0.6 -0.8" cutoff="60" exponent="2" attenuation="1 0.2 0"/>
    <camera name="c" pos="0 -1.6 0.35" xyaxes="1 0 0 0 0.1 1" fovy="45"/>
    <geom name="box" type="box" pos="-0.45 0 0.2" size="0.2 0.2 0.2" material="lin"/>
    <geom name="ball" type="sphere" pos="0.45 0 0.2" size="0.2" material="srgb"/>
    <geom name="mesh" type="mesh" mesh="tri" pos="0 0 0" material="lin"/>
  </worldbody>
</mujoco>"""


def setup(size=12):
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, ProxyRenderer(model, size, size)


def test_texture_gradcheck():
    model, data, proxy = setup(12)
    gb = proxy.gbuffer(data, "c")
    for name in ("lin", "srgb"):
        base = torch.tensor(get_texture(model, name), dtype=torch.float64)
        tex = (0.15 + 0.7 * base).requires_grad_(True)  # away from the sRGB kink at 0.04
        assert (gb.texture == model.texture(name).id).any(), name

        def image(t, name=name):
            return proxy.shade(gb, {name: t})

        assert torch.autograd.gradcheck(image, (tex,), eps=1e-6, atol=1e-5, rtol=1e-4,
                                        fast_mode=True)
        g = torch.autograd.grad(image(tex).sum(), tex)[0]
        assert g.abs().sum() > 0


def test_vertex_gradients_match_finite_differences():
    model, data, proxy = setup(48)
    mid = model.mesh("tri").id
    va, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
    verts0 = torch.tensor(model.mesh_vert[va:va + nv], dtype=torch.float32)
    seg = proxy.segmentation(data, "c").numpy()
    mask = seg == model.geom("mesh").id
    # keep pixels two away from the mesh's silhouette (the image is smooth there)
    inner = mask.copy()
    for dy, dx in [(dy, dx) for dy in (-2, -1, 0, 1, 2) for dx in (-2, -1, 0, 1, 2)]:
        inner &= np.roll(np.roll(mask, dy, 0), dx, 1)
    assert inner.sum() > 30
    w = torch.from_numpy(inner.astype(np.float32))[..., None] * torch.tensor([0.3, 0.5, 0.2])

    def loss(v):
        return (proxy.render(data, "c", mesh_vertices={"tri": v}).double() * w.double()).sum()

    v = verts0.clone().requires_grad_(True)
    grad = torch.autograd.grad(loss(v), v)[0]
    assert grad.abs().max() > 0
    eps = 1e-3
    fd = torch.zeros_like(verts0)
    with torch.no_grad():
        for i in range(nv):
            for k in range(3):
                dp, dm = verts0.clone(), verts0.clone()
                dp[i, k] += eps
                dm[i, k] -= eps
                fd[i, k] = (loss(dp) - loss(dm)) / (2 * eps)
    scale = fd.abs().max()
    assert scale > 0
    assert torch.allclose(grad, fd, atol=0.05 * scale, rtol=0.05), (grad, fd)


def test_vertex_gradient_reaches_positions_through_barycentrics():
    """Stage 2 alone: d(interpolated attribute)/d(clip positions) vs finite differences."""
    from mjembodied.render.proxy import barycentrics, interpolate, rasterize
    clip = torch.tensor([[-0.6, -0.5, 1.0], [0.7, -0.4, 1.5], [0.1, 0.8, 2.0]],
                        dtype=torch.float64)
    faces = torch.tensor([[0, 1, 2]])
    attr = torch.tensor([[1.0], [2.0], [4.0]], dtype=torch.float64)
    frags = rasterize(clip.float(), faces, torch.zeros(1, dtype=torch.int8), 16, 16, 0.1, 10)
    sel = None

    def f(c):
        nonlocal sel
        pb = barycentrics(c, faces, frags)
        vals = interpolate(attr, faces, pb)[:, 0]
        if sel is None:
            sel = torch.arange(0, vals.shape[0], 3)
        return vals[sel]

    f(clip)
    assert torch.autograd.gradcheck(f, (clip.clone().requires_grad_(True),), eps=1e-6,
                                    atol=1e-6)


def test_bad_mesh_vertices_raise_helpful_errors():
    model, data, proxy = setup()
    with pytest.raises(ValueError, match="unknown mesh 'trj'.*did you mean 'tri'"):
        proxy.render(data, "c", mesh_vertices={"trj": torch.zeros(4, 3)})
    with pytest.raises(ValueError, match=r"shape \(4, 3\)"):
        proxy.render(data, "c", mesh_vertices={"tri": torch.zeros(3, 3)})

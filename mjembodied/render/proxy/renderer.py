"""ProxyRenderer: a differentiable torch re-implementation of MuJoCo's classic renderer."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import torch

from mjembodied.errors import did_you_mean

from .. import textures as _textures
from . import interp as _interp
from . import texture as _tex
from .gbuffer import GBuffer, RenderOutput
from .raster import RasterSettings, rasterize
from .scene import CameraPose, SceneReader, gl_camera, make_mjv_camera, pose_camera
from . import relight as _relight
from .shade import modulate


@dataclasses.dataclass
class ProxySettings:
    """Renderer settings (defaults reproduce MuJoCo with shadows and MSAA off).

    raster: rasterizer settings; lod_norm: "l2" (OpenGL's ρ) or "max" (llvmpipe-style
    component maximum); scene_option: ``mujoco.MjvOption`` used for ``mjv_updateScene``
    (None: MuJoCo's defaults, as ``mujoco.Renderer`` uses).
    """

    raster: RasterSettings = dataclasses.field(default_factory=RasterSettings)
    lod_norm: str = "l2"
    scene_option: object = None


class ProxyRenderer:
    """Differentiable proxy for :class:`mjembodied.render.Renderer`.

    ``render(data, camera, textures=None)`` returns a (H, W, 3) float32 tensor in [0, 1]
    that matches MuJoCo's RGB image; ``textures`` maps texture names to (h, w, c) tensors in
    [0, 1] (the layout of :func:`mjembodied.render.get_texture`) that replace the model's,
    and gradients flow from the image to them. ``camera`` is a camera name or id (-1 free
    camera), a ``mujoco.MjvCamera`` or a :class:`CameraPose`.

    For texture-only optimisation build a :class:`GBuffer` once per view with
    :meth:`gbuffer` (or :meth:`gbuffers` for several views) and call :meth:`shade`; it also
    takes ``materials`` / ``lights`` substitutes (material rgba, specular, shininess,
    emission; light colours, position, direction — :mod:`mjembodied.render.materials`),
    re-lighting the cached views per vertex with gradients to those values.

    Example::

        proxy = ProxyRenderer(model, 224, 224)
        tex = torch.tensor(get_texture(model, "wood"), requires_grad=True)
        img = proxy.render(data, "ego", textures={"wood": tex})   # (224, 224, 3)
        img.mean().backward()                                     # tex.grad
    """

    def __init__(self, model: mujoco.MjModel, height: int = 224, width: int = 224,
                 settings: ProxySettings | None = None, max_geom: int = 10000):
        if height < 1 or width < 1:
            raise ValueError(f"image size must be positive, got {height}x{width}")
        self.model = model
        self.height, self.width = int(height), int(width)
        self.settings = settings or ProxySettings()
        if self.settings.lod_norm not in ("l2", "max"):
            raise ValueError(f"lod_norm must be 'l2' or 'max', got {self.settings.lod_norm!r}")
        self._reader = SceneReader(model)
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._option = self.settings.scene_option or mujoco.MjvOption()
        self._pyramids: dict[int, tuple] = {}
        self._warn_static()

    # -- public API ----------------------------------------------------------------------
    def render(self, data: mujoco.MjData, camera=-1, textures: dict | None = None,
               mesh_vertices: dict | None = None, materials: dict | None = None,
               lights: dict | None = None) -> torch.Tensor:
        """RGB image (H, W, 3) float32 in [0, 1] of ``data`` seen from ``camera``.

        ``textures``: {texture name: (h, w, c) float tensor in [0, 1]} replacing the model's
        texels (stored values, like :func:`get_texture`; sRGB-tagged ones are linearised).
        ``mesh_vertices``: {mesh name: (nvert, 3) tensor in the mesh frame of
        ``model.mesh_vert``} replacing vertex positions; gradients reach them through
        rasterized coverage-preserving barycentrics, texture coordinates and lighting
        distances (normals stay the model's). ``materials`` / ``lights``: substitute
        material and light values, as in :meth:`shade`.
        """
        return self.shade(self.gbuffer(data, camera, mesh_vertices), textures, materials,
                          lights)[0]

    def render_all(self, data: mujoco.MjData, camera=-1, textures: dict | None = None,
                   mesh_vertices: dict | None = None, materials: dict | None = None,
                   lights: dict | None = None) -> RenderOutput:
        """RGB, depth and segmentation of one view (batch dimension 1)."""
        gb = self.gbuffer(data, camera, mesh_vertices)
        return RenderOutput(self.shade(gb, textures, materials, lights), gb.depth,
                            gb.segmentation)

    def depth(self, data: mujoco.MjData, camera=-1) -> torch.Tensor:
        """Eye depth (H, W) float32 in metres, like ``Renderer.render(..., "depth")``."""
        with torch.no_grad():
            return self.gbuffer(data, camera).depth[0]

    def segmentation(self, data: mujoco.MjData, camera=-1) -> torch.Tensor:
        """Geom id per pixel (H, W) int64, -1 background."""
        with torch.no_grad():
            return self.gbuffer(data, camera).segmentation[0]

    def gbuffers(self, data, cameras: list) -> GBuffer:
        """One batched G-buffer for several views; ``data`` is one MjData or a list."""
        datas = data if isinstance(data, (list, tuple)) else [data] * len(cameras)
        if len(datas) != len(cameras):
            raise ValueError(f"got {len(datas)} MjData for {len(cameras)} cameras")
        return GBuffer.stack([self.gbuffer(d, c) for d, c in zip(datas, cameras)])

    def render_batch(self, data, cameras: list, textures: dict | None = None,
                     materials: dict | None = None, lights: dict | None = None) -> torch.Tensor:
        """RGB images (B, H, W, 3) of several views, shaded in one pass."""
        return self.shade(self.gbuffers(data, cameras), textures, materials, lights)

    def gbuffer(self, data: mujoco.MjData, camera=-1,
                mesh_vertices: dict | None = None) -> GBuffer:
        """Rasterize and interpolate one view (stages 1-2) and sample the model textures."""
        m, h, w = self.model, self.height, self.width
        mjcam = make_mjv_camera(m, camera)
        if mjcam is None and not isinstance(camera, CameraPose):
            raise ValueError(f"unsupported camera {camera!r}")
        mujoco.mjv_updateScene(m, data, self._option, None,
                               mjcam if mjcam is not None else _dummy_camera(m),
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        if isinstance(camera, CameraPose):
            cam = pose_camera(m, camera, w, h)
        else:
            cam = gl_camera(self._scene, w, h)
        geo = self._reader.geometry(self._scene, cam.pos, self.settings.raster.cull_backfaces,
                                    self._check_mesh_vertices(mesh_vertices))
        lights = self._reader.lights(self._scene, data)
        if isinstance(camera, CameraPose):
            lights = self._pose_headlight(lights, cam)
        mat = cam.clip_matrix()
        clip = geo.positions @ mat[:, :3].T + mat[:, 3]
        frags = rasterize(clip, geo.faces, geo.face_cull, h, w, cam.near, cam.far,
                          self.settings.raster)
        pb = _interp.barycentrics(clip, geo.faces, frags)
        # Gouraud: light only the corners of visible triangles, then interpolate
        vis, local = torch.unique(pb.face, return_inverse=True)
        corners = geo.faces[vis].reshape(-1)                       # (3 Fv,)
        npix = h * w
        li = _relight.LightingInputs(
            geo.positions[corners], geo.normals[corners], geo.vertex_slot[corners],
            torch.as_tensor(cam.pos, dtype=torch.float32), lights, pb.pixel, local, pb.bary,
            npix, geo.slot_geom, geo.slot_material, geo.slot_rgba_from_material,
            geo.slot_rgba, geo.slot_specular, geo.slot_shininess, geo.slot_emission)
        lit = _relight.pixel_colours(li, _relight.corner_colours(li))
        uv_p = _interp.interpolate(geo.uvs, geo.faces, pb)
        if not uv_p.requires_grad:  # texture coordinates move only with vertex gradients
            uv_p = uv_p.detach()
        uv = torch.zeros(npix, 2, dtype=uv_p.dtype).index_copy(0, pb.pixel, uv_p)
        face_slot = geo.vertex_slot[geo.faces[pb.face, 0]]
        tex_id = torch.full((npix,), -1, dtype=torch.int64)
        tex_id[pb.pixel] = geo.slot_texture[face_slot]
        lam = torch.zeros(npix)
        lam[pb.pixel] = self._lod(pb, geo, tex_id[pb.pixel])
        base, plans = self._sample_model(tex_id, uv, lam)
        depth = torch.full((npix,), float(cam.far))
        depth[pb.pixel] = pb.depth.detach()
        seg = torch.full((npix,), -1, dtype=torch.int64)
        seg[pb.pixel] = geo.slot_geom[face_slot]
        return GBuffer(1, h, w, lit, uv, lam, tex_id, base, depth.view(1, h, w),
                       seg.view(1, h, w), plans, (li,))

    def shade(self, gbuffer: GBuffer, textures: dict | None = None,
              materials: dict | None = None, lights: dict | None = None) -> torch.Tensor:
        """Stages 3-4 on a cached G-buffer -> (B, H, W, 3) float32 in [0, 1].

        Only pixels of the substituted ``textures`` are re-sampled; the rest reuse the
        G-buffer's model-texture samples. ``materials`` ({key: {"rgba", "specular",
        "shininess", "emission"}}) and ``lights`` ({key: {"diffuse", "ambient", "specular",
        "pos", "dir"}}) substitute model values (keys, fields and frames as in
        :mod:`mjembodied.render.materials`; values float tensors, gradients reach them):
        the views are then re-lit per vertex from the G-buffer's lighting inputs; without
        them the cached ``gbuffer.lit`` is used and the result is unchanged. Substitutes
        that touch no pixel get zero gradients.
        """
        lit = gbuffer.lit
        if materials or lights:
            lit = self._relit(gbuffer, _relight.resolve(self.model, materials, lights))
        tex = gbuffer.base
        rows_all, vals_all = [], []   # one index_copy for all textures (disjoint pixels)
        for name, value in (textures or {}).items():
            tid = _textures.texture_id(self.model, name)
            value = self._check_texture(name, tid, value)
            plan = gbuffer.plans.get(tid)
            if plan is None:  # not in view: zero gradient, graph still connected
                tex = tex + 0.0 * value.sum()
                continue
            pyr = _tex.build_pyramid(value, self._is_srgb(tid))
            if gbuffer.uv.requires_grad:  # shape gradients: sample differentiably in uv
                rows = plan.rows
                vals = _tex.sample(pyr, gbuffer.uv[rows], gbuffer.lod[rows])[:, :3]
            else:
                vals = plan.apply(pyr.texels[:, :3].contiguous())
            dtype = torch.promote_types(tex.dtype, vals.dtype)   # float64 for gradcheck
            tex = tex.to(dtype)
            rows_all.append(plan.rows)
            vals_all.append(vals)
        if rows_all:
            tex = tex.index_copy(0, torch.cat(rows_all), torch.cat([v.to(tex.dtype) for v in vals_all]))
        colour = modulate(lit, tex)
        return colour.view(gbuffer.batch, gbuffer.height, gbuffer.width, 3)

    def _relit(self, gbuffer: GBuffer, subs) -> torch.Tensor:
        """Lit colours (BHW, 3) of every view with the resolved substitutes."""
        if len(gbuffer.lighting) != gbuffer.batch:
            raise ValueError("this G-buffer has no lighting inputs, so materials / lights "
                             "cannot be substituted: build it with ProxyRenderer.gbuffer / "
                             "gbuffers (or GBuffer.stack of such G-buffers)")
        lit = torch.cat([_relight.relight(li, subs) for li in gbuffer.lighting])
        connect = sum((0.0 * v.sum() for v in subs.tensors()), torch.zeros((), dtype=lit.dtype))
        return lit + connect   # substitutes outside every view still get (zero) gradients

    # -- internals -----------------------------------------------------------------------
    def _check_texture(self, name, tid, value) -> torch.Tensor:
        m = self.model
        shape = (int(m.tex_height[tid]), int(m.tex_width[tid]), int(m.tex_nchannel[tid]))
        if not torch.is_tensor(value):
            value = torch.as_tensor(np.asarray(value), dtype=torch.float32)
        if tuple(value.shape) != shape:
            raise ValueError(f"texture {name!r} has shape {shape} (H, W, C); got "
                             f"{tuple(value.shape)}")
        if not value.is_floating_point():
            raise ValueError(f"texture {name!r} must be a float tensor in [0, 1], got "
                             f"{value.dtype}")
        return value

    def _check_mesh_vertices(self, mesh_vertices: dict | None) -> dict | None:
        m = self.model
        for name, verts in (mesh_vertices or {}).items():
            mid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MESH, name) \
                if isinstance(name, str) else -1
            if mid < 0:
                names = [m.mesh(i).name for i in range(m.nmesh)]
                hint = did_you_mean(name, names) or f"the model has meshes {names}"
                raise ValueError(f"unknown mesh {name!r} in mesh_vertices; {hint}")
            shape = (int(m.mesh_vertnum[mid]), 3)
            if not torch.is_tensor(verts) or tuple(verts.shape) != shape or \
                    not verts.is_floating_point():
                got = tuple(verts.shape) if hasattr(verts, "shape") else type(verts).__name__
                raise ValueError(f"mesh_vertices[{name!r}] must be a float tensor of shape "
                                 f"{shape} (the mesh's model.mesh_vert rows); got {got}")
        return mesh_vertices

    def _is_srgb(self, tid: int) -> bool:
        return int(self.model.tex_colorspace[tid]) == int(mujoco.mjtColorSpace.mjCOLORSPACE_SRGB)

    def _pyramid(self, tid: int) -> _tex.MipPyramid:
        """Mip pyramid of model texture ``tid``, rebuilt when its ``model.tex_data`` or
        colour space changed."""
        sl, shape = _textures.texture_slice(self.model, tid)
        raw = self.model.tex_data[sl]
        srgb = self._is_srgb(tid)
        hit = self._pyramids.get(tid)
        if hit is not None and hit[1] == srgb and np.array_equal(hit[0], raw):
            return hit[2]
        arr = raw.reshape(shape).astype(np.float32) / 255.0
        pyr = _tex.build_pyramid(torch.from_numpy(arr), srgb)
        self._pyramids[tid] = (raw.copy(), srgb, pyr)
        return pyr

    def invalidate_textures(self) -> None:
        """Forget cached model-texture pyramids (they are also checked against
        ``model.tex_data`` on every use, so edits are picked up automatically)."""
        self._pyramids.clear()

    def _lod(self, pb, geo, tex_id) -> torch.Tensor:
        lam = torch.zeros(tex_id.shape[0])
        sel = torch.nonzero(tex_id >= 0).squeeze(1)
        if sel.numel() == 0:
            return lam
        faces = geo.faces[pb.face[sel]]
        sub = _interp.PixelBarycentrics(pb.pixel[sel], pb.face[sel], pb.bary[sel].detach(),
                                        pb.depth[sel].detach(), pb.adj[sel].detach(),
                                        pb.det[sel].detach())
        b00, b10, b01 = _interp.quad_barycentrics(sub, self.height, self.width)
        uvc = geo.uvs[faces]                                   # (S, 3, 2)
        at = [(b[..., None] * uvc).sum(1) for b in (b00, b10, b01)]
        m = self.model
        tid = tex_id[sel]
        tw = torch.as_tensor(m.tex_width, dtype=torch.float32)[tid]
        th = torch.as_tensor(m.tex_height, dtype=torch.float32)[tid]
        lam[sel] = _tex.lod(*at, tw, th, self.settings.lod_norm)
        return lam

    def _sample_model(self, tex_id, uv, lam):
        """Model-texture colours (R, 3) (1 where untextured) and a sampling plan per texture.

        tex_id (R,), uv (R, 2), lam (R,) are dense per pixel."""
        base = torch.ones(tex_id.shape[0], 3)
        plans = {}
        for tid in torch.unique(tex_id).tolist():
            if tid < 0:
                continue
            idx = torch.nonzero(tex_id == tid).squeeze(1)
            pyr = self._pyramid(tid)
            taps, wts = _tex.trilinear_taps(pyr, uv[idx].detach(), lam[idx])
            plan = _tex.SamplingPlan(idx, taps, wts, pyr.texels.shape[0])
            plans[tid] = plan
            if uv.requires_grad:
                base = base.index_copy(0, idx, _tex.sample(pyr, uv[idx], lam[idx])[:, :3])
            else:
                base[idx] = plan.matrix @ pyr.texels[:, :3].contiguous()
        return base, plans

    def _pose_headlight(self, lights, cam):
        """Re-aim the headlight (scene light 0 when active) at an explicit camera pose."""
        if self._scene.nlight and self._scene.lights[0].headlight and lights.kind.numel():
            pos = lights.pos.clone()
            d = lights.dir.clone()
            pos[0] = torch.as_tensor(cam.pos, dtype=torch.float32)
            d[0] = torch.as_tensor(cam.forward, dtype=torch.float32)
            return dataclasses.replace(lights, pos=pos, dir=d)
        return lights

    def _warn_static(self) -> None:
        m = self.model
        if any(m.tex_type[i] == mujoco.mjtTexture.mjTEXTURE_SKYBOX for i in range(m.ntex)):
            self._reader.warn_once("skybox", "the skybox is not rendered (background stays "
                                   "black)")
        if m.nskin:
            self._reader.warn_once("skin", "skins are not rendered")
        if m.nflex:
            self._reader.warn_once("flex", "flexes are not rendered")
        if m.vis.quality.shadowsize > 0 and np.any(m.light_castshadow):
            self._reader.warn_once("shadow", "shadows are not rendered; MuJoCo draws them "
                                   "for castshadow lights unless vis.quality.shadowsize = 0 "
                                   "or the mjRND_SHADOW scene flag is off")
        if m.vis.quality.offsamples > 0:
            self._reader.warn_once("msaa", "multi-sample anti-aliasing is not reproduced; "
                                   "set vis.quality.offsamples = 0 for matching edges")

    def close(self) -> None:
        """Nothing to release (no GL context); present for symmetry with Renderer."""

    def __enter__(self) -> "ProxyRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _dummy_camera(model) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    return cam

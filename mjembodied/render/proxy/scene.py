"""Turn a compiled MjModel + MjData into world-space triangle tensors, lights and a camera.

Visibility, materials, geom-rgba precedence, hidden groups, the headlight and camera poses
come from MuJoCo's own ``mjv_updateScene`` (the very scene the classic renderer draws), so
the proxy reads only the compiled model and data.
"""

from __future__ import annotations

import dataclasses
import warnings

import mujoco
import numpy as np
import torch

from . import primitives

_G = mujoco.mjtGeom
MAX_GL_LIGHTS = 8  # fixed-function OpenGL lights; MuJoCo's GL_LIGHT0+i beyond this are ignored
# A geom rgba of exactly this value defers to the geom's material rgba (mjv_updateScene).
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], np.float32)
SUPPORTED = {int(_G.mjGEOM_PLANE), int(_G.mjGEOM_SPHERE), int(_G.mjGEOM_CAPSULE),
             int(_G.mjGEOM_ELLIPSOID), int(_G.mjGEOM_CYLINDER), int(_G.mjGEOM_BOX),
             int(_G.mjGEOM_MESH)}


@dataclasses.dataclass(frozen=True)
class SceneGeometry:
    """Triangle soup of everything MuJoCo draws for one frame (float32 unless noted).

    positions (V, 3) world metres; normals (V, 3) world unit normals; uvs (V, 2) texture
    coordinates (s, t) as OpenGL receives them; faces (F, 3) int64; vertex_slot (V,) int64
    index into the per-geom tables; slot_geom (G,) int64 MuJoCo geom id (-1: not a geom);
    slot_rgba (G, 4); slot_specular, slot_shininess (GL exponent), slot_emission (G,);
    slot_texture (G,) int64 texture id or -1; face_cull (F,) int8 (+1 cull back faces,
    -1 cull front faces, 0 none); slot_material (G,) int64 material id or -1;
    slot_rgba_from_material (G,) bool: the slot's rgba is its material's (MuJoCo uses it
    while the geom's own rgba is the default 0.5 0.5 0.5 1).
    """

    positions: torch.Tensor
    normals: torch.Tensor
    uvs: torch.Tensor
    faces: torch.Tensor
    vertex_slot: torch.Tensor
    face_cull: torch.Tensor
    slot_geom: torch.Tensor
    slot_rgba: torch.Tensor
    slot_specular: torch.Tensor
    slot_shininess: torch.Tensor
    slot_emission: torch.Tensor
    slot_texture: torch.Tensor
    slot_material: torch.Tensor | None = None
    slot_rgba_from_material: torch.Tensor | None = None


@dataclasses.dataclass(frozen=True)
class SceneLights:
    """Enabled GL lights (L of them), world frame. kind: 0 spot, 1 directional.

    ``ids`` / ``frame_pos`` / ``frame_rot`` say which model light each one is and the frame
    its ``model.light_pos`` / ``light_dir`` are given in (for material / light substitutes).
    """

    kind: torch.Tensor          # (L,) int64
    pos: torch.Tensor           # (L, 3)
    dir: torch.Tensor           # (L, 3) unit, direction the light points
    ambient: torch.Tensor       # (L, 3)
    diffuse: torch.Tensor       # (L, 3)
    specular: torch.Tensor      # (L, 3)
    attenuation: torch.Tensor   # (L, 3) constant, linear, quadratic
    cutoff: torch.Tensor        # (L,) degrees
    exponent: torch.Tensor      # (L,)
    global_ambient: float
    ids: torch.Tensor | None = None        # (L,) int64 model light id, -1 the headlight
    frame_pos: torch.Tensor | None = None  # (L, 3) world position of the light's body
    frame_rot: torch.Tensor | None = None  # (L, 3, 3) world rotation of the light's body


@dataclasses.dataclass(frozen=True)
class GLCamera:
    """A perspective OpenGL camera as MuJoCo's ``setView`` builds it (world frame)."""

    pos: np.ndarray       # (3,)
    forward: np.ndarray   # (3,) unit
    up: np.ndarray        # (3,) unit
    near: float
    far: float
    left: float           # frustum at the near plane
    right: float
    bottom: float
    top: float

    def clip_matrix(self) -> torch.Tensor:
        """(3, 4) float32 matrix taking homogeneous world points to clip (X, Y, W).

        X / W and Y / W are OpenGL NDC in [-1, 1] (y up); W is the eye-space depth in metres.
        """
        right = np.cross(self.forward, self.up)
        rot = np.stack([right, self.up, self.forward])            # eye axes x, y, depth
        view = np.concatenate([rot, -(rot @ self.pos)[:, None]], 1)  # (3, 4)
        sx = 2 * self.near / (self.right - self.left)
        sy = 2 * self.near / (self.top - self.bottom)
        cx = (self.right + self.left) / (self.right - self.left)
        cy = (self.top + self.bottom) / (self.top - self.bottom)
        proj = np.array([[sx, 0, -cx], [0, sy, -cy], [0, 0, 1.0]])
        # eye depth d = forward . (P - pos); X = sx x - cx d
        return torch.as_tensor(proj @ view, dtype=torch.float32)


@dataclasses.dataclass(frozen=True)
class CameraPose:
    """An explicit camera: world position, orientation like ``data.cam_xmat`` and fovy.

    pos (3,) metres; xmat (3, 3) whose columns are the camera's x (right), y (up) and z
    (backwards) axes in the world; fovy in degrees (vertical field of view).
    """

    pos: tuple
    xmat: tuple
    fovy: float = 45.0


def gl_camera(scene: mujoco.MjvScene, width: int, height: int) -> GLCamera:
    """The mono camera MuJoCo renders ``scene`` with (average of the two stereo eyes)."""
    cam = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])
    if cam.orthographic:
        raise ValueError("orthographic cameras are not supported by the proxy renderer")
    half = cam.frustum_width if cam.frustum_width else \
        0.5 * width / height * (cam.frustum_top - cam.frustum_bottom)
    fwd = np.asarray(cam.forward, np.float64)
    up = np.asarray(cam.up, np.float64)
    return GLCamera(np.asarray(cam.pos, np.float64), fwd / np.linalg.norm(fwd),
                    up / np.linalg.norm(up), float(cam.frustum_near), float(cam.frustum_far),
                    float(cam.frustum_center - half), float(cam.frustum_center + half),
                    float(cam.frustum_bottom), float(cam.frustum_top))


def pose_camera(model: mujoco.MjModel, pose: CameraPose, width: int, height: int) -> GLCamera:
    """GLCamera for an explicit pose, with MuJoCo's znear / zfar (vis.map x stat.extent)."""
    xmat = np.asarray(pose.xmat, np.float64).reshape(3, 3)
    near = float(model.vis.map.znear * model.stat.extent)
    far = float(model.vis.map.zfar * model.stat.extent)
    top = near * np.tan(np.deg2rad(pose.fovy) / 2)
    half = 0.5 * width / height * 2 * top
    return GLCamera(np.asarray(pose.pos, np.float64), -xmat[:, 2], xmat[:, 1], near, far,
                    -half, half, -top, top)


def make_mjv_camera(model: mujoco.MjModel, camera) -> mujoco.MjvCamera | None:
    """An ``MjvCamera`` for a camera name / id / MjvCamera (like ``mujoco.Renderer``)."""
    if isinstance(camera, mujoco.MjvCamera):
        return camera
    if isinstance(camera, CameraPose):
        return None
    from ..renderer import camera_id
    cid = camera_id(model, camera)
    cam = mujoco.MjvCamera()
    cam.fixedcamid = cid
    if cid == -1:
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        mujoco.mjv_defaultFreeCamera(model, cam)
    else:
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    return cam


class SceneReader:
    """Caches object-space tessellations and turns an ``MjvScene`` into tensors."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        q = model.vis.quality
        self._nslice, self._nstack, self._nquads = int(q.numslices), int(q.numstacks), \
            int(q.numquads)
        self._cache: dict = {}
        self._mesh_verts: dict = {}   # mesh cache key -> the mesh_vert rows it was built from
        self._warned: set = set()
        self._mesh_dataid_doubled = _mesh_dataid_doubled(model)

    def warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(f"ProxyRenderer: {message}", RuntimeWarning, stacklevel=3)

    # -- object-space pieces -------------------------------------------------------------
    def _pieces(self, g) -> list:
        """Object-space pieces ``(verts, normals, faces, uv, kind, extra)`` of mjvGeom ``g``.

        verts / normals (n, 3) are in the geom frame in metres, faces (m, 3). ``kind`` says
        how ``uv`` (n, 2) becomes texture coordinates: "canonical" (MuJoCo's built-in UVs,
        multiplied by the material's texrepeat), "texcoord" (a mesh's own coordinates) or
        "texgen" (``uv`` holds the object x, y for MuJoCo's GL_OBJECT_LINEAR planes).
        """
        t, size = int(g.type), np.asarray(g.size, np.float64)
        m = self.model
        if t == _G.mjGEOM_MESH:
            key = ("mesh", int(g.dataid))
        elif t == _G.mjGEOM_PLANE:
            key = ("plane", tuple(m.geom_size[g.objid]),
                   tuple(m.mat_texrepeat[g.matid]) if g.matid >= 0 else None)
        else:
            key = (t, tuple(np.round(size, 9)))
        hit = self._cache.get(key)
        if hit is not None and (t != _G.mjGEOM_MESH or self._mesh_current(key, g)):
            return hit
        ns, nk, nq = self._nslice, self._nstack, self._nquads

        def scaled(v, n, f, uv, scale, offset=(0, 0, 0)):
            n = n / scale
            n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            return v * scale + np.asarray(offset), n, f, uv, "canonical", None

        if t == _G.mjGEOM_MESH:
            pieces = [self._mesh_piece(self._mesh_id(g))]
            self._mesh_verts[key] = self._mesh_rows(self._mesh_id(g)).copy()
        elif t == _G.mjGEOM_PLANE:
            matid = int(g.matid)
            gsize = m.geom_size[g.objid]
            rep = m.mat_texrepeat[matid] if matid >= 0 else None
            v, n, f = primitives.plane_grid(gsize, rep, float(m.vis.map.zfar * m.stat.extent))
            unit = v[:, :2] / np.where(gsize[:2] > 0, gsize[:2], 1.0)
            uv = np.stack([(unit[:, 0] + 1) / 2, (1 - unit[:, 1]) / 2], 1)
            pieces = [(v, n, f, uv, "canonical", None)]
        elif t in (_G.mjGEOM_SPHERE, _G.mjGEOM_ELLIPSOID):
            pieces = [scaled(*primitives.sphere(ns, nk), size)]
        elif t == _G.mjGEOM_CYLINDER:
            pieces = [scaled(*primitives.cylinder(ns, nk), size)]
        elif t == _G.mjGEOM_BOX:
            pieces = [scaled(*primitives.box(nq), size)]
        elif t == _G.mjGEOM_CAPSULE:
            side, top, bottom = primitives.capsule_parts(ns, nk)
            hl = size[2]
            av = 0.5 * (size[0] + size[1])
            pieces = [scaled(*side, np.array([size[0], size[1], hl])),
                      scaled(*top, np.array([size[0], size[1], av]), (0, 0, hl - av)),
                      scaled(*bottom, np.array([size[0], size[1], av]), (0, 0, av - hl))]
        else:
            raise AssertionError(t)
        self._cache[key] = pieces
        return pieces

    def _mesh_rows(self, mid: int) -> np.ndarray:
        va = int(self.model.mesh_vertadr[mid])
        return self.model.mesh_vert[va:va + int(self.model.mesh_vertnum[mid])]

    def _mesh_current(self, key, g) -> bool:
        """Whether the cached tessellation of mesh geom ``g`` still has the model's vertices
        (``model.mesh_vert`` edited at run time, e.g. a shape attack's write-back)."""
        return np.array_equal(self._mesh_verts.get(key), self._mesh_rows(self._mesh_id(g)))

    def _mesh_id(self, g) -> int:
        did = int(g.dataid)
        return did // 2 if self._mesh_dataid_doubled else did

    def _mesh_piece(self, mid: int):
        """Mesh ``mid`` as MuJoCo uploads it: per-corner normals, optional texcoords."""
        m = self.model
        va, fa, fn = m.mesh_vertadr[mid], m.mesh_faceadr[mid], m.mesh_facenum[mid]
        na, ta = m.mesh_normaladr[mid], m.mesh_texcoordadr[mid]
        face = m.mesh_face[fa:fa + fn].astype(np.int64)
        verts = m.mesh_vert[va:va + m.mesh_vertnum[mid]].astype(np.float64)
        v = verts[face].reshape(-1, 3)
        corner_n = m.mesh_normal[na + m.mesh_facenormal[fa:fa + fn].astype(np.int64)]
        corner_n = corner_n.astype(np.float64)  # (fn, 3, 3)
        tri = verts[face]
        fnorm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        fnorm /= np.maximum(np.linalg.norm(fnorm, axis=1, keepdims=True), 1e-30)
        if ta >= 0:
            uv = m.mesh_texcoord[ta + m.mesh_facetexcoord[fa:fa + fn].astype(np.int64)]
            uv = uv.reshape(-1, 2).astype(np.float64)
            kind = "texcoord"
            n = corner_n
        else:  # sharp edges: MuJoCo swaps in the face normal where they disagree
            dots = np.einsum("fkc,fc->fk", corner_n, fnorm)
            n = np.where((dots < 0.8)[..., None], fnorm[:, None, :], corner_n)
            uv, kind = v[:, :2].copy(), "texgen"
        n = n.reshape(-1, 3)
        faces = np.arange(3 * fn, dtype=np.int64).reshape(-1, 3)
        return v, n, faces, uv, kind, face

    # -- per frame -----------------------------------------------------------------------
    def geometry(self, scene: mujoco.MjvScene, headpos: np.ndarray, cull: bool,
                 mesh_vertices: dict | None = None) -> SceneGeometry:
        """World-space triangles of every drawable geom in ``scene``.

        ``mesh_vertices`` maps mesh names to (nvert, 3) tensors (mesh frame) that replace
        ``model.mesh_vert`` — gradients flow from the image to them.
        """
        m = self.model
        pos_l, nrm_l, uv_l, face_l, vslot_l, cull_l = [], [], [], [], [], []
        slots = {k: [] for k in ("geom", "rgba", "spec", "shin", "emis", "tex", "mat",
                                 "from_mat")}
        nv = 0
        mesh_vertices = mesh_vertices or {}
        for i in range(scene.ngeom):
            g = scene.geoms[i]
            t = int(g.type)
            if t not in SUPPORTED:
                self.warn_once(f"type{t}", f"cannot render geoms of type "
                               f"{mujoco.mjtGeom(t).name}; they are left out")
                continue
            if g.rgba[3] < 0.995 and t != _G.mjGEOM_PLANE:
                self.warn_once("transparent", "transparent geoms (rgba alpha < 0.995) are "
                               "drawn opaque; MuJoCo blends them")
            if g.reflectance > 0 and t in (_G.mjGEOM_PLANE, _G.mjGEOM_BOX) and \
                    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION]:
                self.warn_once("reflect", "reflective materials (reflectance > 0) are drawn "
                               "without reflections")
            rot = np.asarray(g.mat, np.float64).reshape(3, 3)
            gpos = np.asarray(g.pos, np.float64)
            behind = float((headpos - gpos) @ rot[:, 2]) < 0
            if t == _G.mjGEOM_PLANE and behind:
                self.warn_once("behind", "a plane seen from behind is drawn opaque; MuJoCo "
                               "draws it 70% transparent")
            matid = int(g.matid)
            texid = -1
            if matid >= 0:
                texid = int(m.mat_texid[matid, mujoco.mjtTextureRole.mjTEXROLE_RGB])
                if texid >= 0 and m.tex_type[texid] != mujoco.mjtTexture.mjTEXTURE_2D:
                    self.warn_once(f"cube{texid}", f"cube texture {m.texture(texid).name!r} "
                                   "is not rendered (only 2D textures are)")
                    texid = -1
            rep = np.zeros(2)
            if texid >= 0:
                rep = np.asarray(g.texrepeat, np.float64).copy()
                size = np.asarray(g.size, np.float64)
                if g.texuniform:
                    rep = np.where(size[:2] > 0, rep * size[:2], rep)
            slot = len(slots["geom"])
            for v, n, f, uv, kind, face in self._pieces(g):
                if t == _G.mjGEOM_MESH and mesh_vertices:
                    name = m.mesh(self._mesh_id(g)).name
                    if name in mesh_vertices:
                        v = mesh_vertices[name][torch.as_tensor(face.reshape(-1))]
                if torch.is_tensor(v):
                    rt = torch.as_tensor(rot, dtype=v.dtype)
                    wv = v @ rt.T + torch.as_tensor(gpos, dtype=v.dtype)
                else:
                    wv = v @ rot.T + gpos
                pos_l.append(wv)
                nrm_l.append(n @ rot.T)
                uv_l.append(self._texcoords(g, uv, kind, rep))
                face_l.append(f + nv)
                vslot_l.append(np.full(len(v), slot, np.int64))
                mode = 0
                if scene.flags[mujoco.mjtRndFlag.mjRND_CULL_FACE]:
                    mode = -1 if (t == _G.mjGEOM_PLANE and behind) else 1
                if not cull:
                    mode = 0
                cull_l.append(np.full(len(f), mode, np.int8))
                nv += len(v)
            gid = int(g.objid) if g.objtype == mujoco.mjtObj.mjOBJ_GEOM else -1
            slots["geom"].append(gid)
            slots["rgba"].append(np.asarray(g.rgba, np.float64))
            slots["spec"].append(float(g.specular))
            slots["shin"].append(float(g.shininess) * 128.0)
            slots["emis"].append(float(g.emission))
            slots["tex"].append(texid)
            slots["mat"].append(matid)
            slots["from_mat"].append(bool(gid >= 0 and matid >= 0 and
                                          np.array_equal(m.geom_rgba[gid], _DEFAULT_RGBA)))
        f32 = torch.float32
        if not pos_l:
            z3 = torch.zeros(0, 3)
            return SceneGeometry(z3, z3, torch.zeros(0, 2), torch.zeros(0, 3, dtype=torch.long),
                                 torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.int8),
                                 *(torch.zeros(0, dtype=d) for d in
                                   (torch.long, f32, f32, f32, f32, torch.long, torch.long,
                                    torch.bool)))
        if any(torch.is_tensor(p) for p in pos_l):
            positions = torch.cat([p.to(f32) if torch.is_tensor(p) else
                                   torch.as_tensor(p, dtype=f32) for p in pos_l])
        else:
            positions = torch.as_tensor(np.concatenate(pos_l), dtype=f32)
        rgba = np.stack(slots["rgba"])
        return SceneGeometry(
            positions=positions,
            normals=torch.as_tensor(np.concatenate(nrm_l), dtype=f32),
            uvs=torch.as_tensor(np.concatenate(uv_l), dtype=f32),
            faces=torch.as_tensor(np.concatenate(face_l)),
            vertex_slot=torch.as_tensor(np.concatenate(vslot_l)),
            face_cull=torch.as_tensor(np.concatenate(cull_l)),
            slot_geom=torch.as_tensor(slots["geom"], dtype=torch.long),
            slot_rgba=torch.as_tensor(rgba, dtype=f32),
            slot_specular=torch.as_tensor(slots["spec"], dtype=f32),
            slot_shininess=torch.as_tensor(slots["shin"], dtype=f32),
            slot_emission=torch.as_tensor(slots["emis"], dtype=f32),
            slot_texture=torch.as_tensor(slots["tex"], dtype=torch.long),
            slot_material=torch.as_tensor(slots["mat"], dtype=torch.long),
            slot_rgba_from_material=torch.as_tensor(slots["from_mat"], dtype=torch.bool))

    def _texcoords(self, g, uv, kind, rep) -> np.ndarray:
        """Texture coordinates (n, 2) OpenGL sees for one piece of mjvGeom ``g``."""
        if kind in ("canonical", "texcoord"):   # MuJoCo scales mesh texcoords too
            return uv * rep
        size = np.asarray(g.size, np.float64)   # texgen planes, pre-scaled mesh data
        scl = np.where(size[:2] > 0, rep / np.maximum(1e-15, size[:2]), rep)
        return np.stack([0.5 * scl[0] * uv[:, 0] - 0.5, -0.5 * scl[1] * uv[:, 1] - 0.5], 1)

    def lights(self, scene: mujoco.MjvScene, data: mujoco.MjData | None = None) -> SceneLights:
        """The lights MuJoCo enables for ``scene`` (no shadows: every light is on).

        ``data`` (the MjData the scene was updated from) gives each light's body frame
        (``frame_pos`` / ``frame_rot``; identity without it)."""
        rows, ids, frames = [], [], []
        n = scene.nlight
        if n > MAX_GL_LIGHTS:
            self.warn_once("nlight", f"{n} lights in the scene; fixed-function OpenGL (and "
                           f"so MuJoCo) uses only the first {MAX_GL_LIGHTS}")
        for i in range(min(n, MAX_GL_LIGHTS)):
            lt = scene.lights[i]
            kind = int(lt.type)
            if kind not in (int(mujoco.mjtLightType.mjLIGHT_SPOT),
                            int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)):
                self.warn_once(f"light{kind}", f"light type "
                               f"{mujoco.mjtLightType(kind).name} is not rendered (MuJoCo's "
                               "classic renderer draws only spot and directional lights)")
                continue
            if int(lt.texid) >= 0:
                self.warn_once("lighttex", "light textures are ignored")
            rows.append((0 if kind == int(mujoco.mjtLightType.mjLIGHT_SPOT) else 1,
                         np.asarray(lt.pos), np.asarray(lt.dir), np.asarray(lt.ambient),
                         np.asarray(lt.diffuse), np.asarray(lt.specular),
                         np.asarray(lt.attenuation), float(lt.cutoff), float(lt.exponent)))
            lid = -1 if lt.headlight else int(lt.id)
            ids.append(lid)
            body = int(self.model.light_bodyid[lid]) if lid >= 0 else -1
            if data is not None and body >= 0:
                frames.append((np.asarray(data.xpos[body]), np.asarray(data.xmat[body])))
            else:
                frames.append((np.zeros(3), np.eye(3).reshape(-1)))
        f32 = torch.float32
        glob = 0.0 if scene.nlight else 0.3

        def col(k, dtype=f32):
            if not rows:
                return torch.zeros((0, 3) if k in (1, 2, 3, 4, 5, 6) else (0,), dtype=dtype)
            return torch.as_tensor(np.array([r[k] for r in rows]), dtype=dtype)

        d = col(2)
        if len(d):
            d = d / d.norm(dim=1, keepdim=True).clamp_min(1e-12)
        frame_pos = torch.as_tensor(np.array([f[0] for f in frames]).reshape(-1, 3),
                                    dtype=f32)
        frame_rot = torch.as_tensor(np.array([f[1] for f in frames]).reshape(-1, 3, 3),
                                    dtype=f32)
        return SceneLights(col(0, torch.long), col(1), d, col(3), col(4), col(5), col(6),
                           col(7), col(8), glob, torch.as_tensor(ids, dtype=torch.long),
                           frame_pos, frame_rot)


def _mesh_dataid_doubled(model: mujoco.MjModel) -> bool:
    """Whether mjvGeom.dataid of a mesh geom is 2 x mesh id (older MuJoCo) or the mesh id."""
    for gid in range(model.ngeom):
        mid = int(model.geom_dataid[gid])
        if model.geom_type[gid] == _G.mjGEOM_MESH and mid > 0:
            data = mujoco.MjData(model)
            mujoco.mj_forward(model, data)
            scn = mujoco.MjvScene(model, maxgeom=max(1000, model.ngeom + 10))
            opt = mujoco.MjvOption()
            opt.geomgroup[:] = 1
            cam = mujoco.MjvCamera()
            mujoco.mjv_defaultFreeCamera(model, cam)
            mujoco.mjv_updateScene(model, data, opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
            for i in range(scn.ngeom):
                g = scn.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid == gid:
                    return int(g.dataid) == 2 * mid
            break
    return False

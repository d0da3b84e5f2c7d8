"""``meshadv``: the question's target object only — texture and optionally vertices — over
EOT views, with no temporal information.

Paper: Xiao et al., "MeshAdv: Adversarial Meshes for Visual Recognition" (CVPR 2019): one
object's texture and / or shape optimised through a differentiable renderer so that a
per-image model misjudges its renderings from sampled viewpoints. Moved onto an embodied
victim that reads a sequence of N views (``scene.steps_used``): every viewpoint is judged on
its own — the sample fed to the victim is that one view in every frame slot the victim
reads (EVR keeps frame 0, whose box names the target) — so no trajectory, attention or
frame weighting is used. Viewpoints: the recorded views the victim reads that show the
target object (≥ ``eot_min_share`` of the pixels, MuJoCo segmentation) plus ``eot_views``
EOT views per target object, one metre from it at azimuths uniform over [0°, 180°] centred
on the side the agent saw it from (free space only; :mod:`~mjembodied.attacks.eot`). The
loss is the mean over viewpoints of the probability of the correct outcome.

Threat model: texel L∞ ≤ ε in stored values on the uint8 grid (the shared budget) on the
target object's textures; with ``vertices=True`` also its mesh vertices, each coordinate
within ±``max_displacement`` metres (mesh frame), re-rasterized every iteration and written
back as new mesh files (as ``shape``). White box through the proxy renderer.

Optimiser: Adam (as MeshAdv) on the texture offsets, learning rate ``lr`` in units of ε
(and ``lr_vertices`` in units of ``max_displacement``), every iterate projected into the
budget and snapped to the uint8 grid (straight-through); the iterate with the lowest loss
is kept.

Defaults: eps 32/255, steps 60, seed 0, objects "target", vertices False,
max_displacement 0.02 m, eot_views 5, eot_distance 1.0 m, eot_min_share 0.002, lr 0.1,
lr_vertices 0.1.

Example::

    from mjembodied import attacks
    result = attacks.get("meshadv", eps=16 / 255, vertices=True)(scene)
    result.objects                        # ['fridge_0'] — the question's target
"""

from __future__ import annotations

import numpy as np
import torch

from .base import Attack, Perturbation
from .eot import facing_from, object_views
from .objective import VictimObjective, stack_samples
from .selection import object_meshes, object_textures, select_objects
from .shape import VertexBudget, clean_vertices, project_vertices


class MeshAdvAttack(Attack):
    """MeshAdv moved onto embodied victims (see the module docstring)."""

    name = "meshadv"
    targets = ("qa", "nav", "evr")
    perturbs = ("texture", "shape")
    defaults = {"objects": "target", "vertices": False, "max_displacement": 0.02,
                "eot_views": 5, "eot_distance": 1.0, "eot_min_share": 0.002, "lr": 0.1,
                "lr_vertices": 0.1}

    def __init__(self, eps: float = 32 / 255, steps: int = 60, seed: int = 0, **params):
        super().__init__(eps=eps, steps=steps, seed=seed, **params)
        p = self.params
        self.vertex_budget = VertexBudget(p["max_displacement"])
        if float(p["lr"]) <= 0 or float(p["lr_vertices"]) <= 0:
            raise ValueError("meshadv: lr and lr_vertices must be > 0")
        if int(p["eot_views"]) < 0:
            raise ValueError(f"meshadv: eot_views must be >= 0, got {p['eot_views']}")

    # -- viewpoints ------------------------------------------------------------------------
    def _viewpoints(self, scene, objective, ids, gen):
        """(recorded positions into ``objective.steps`` that show a target,
        [(MjData, CameraPose, EOTView)] of the EOT views)."""
        from .scene import EGO_OFFSET, camera_pose as step_camera
        p = self.params
        steps = list(objective.steps)
        geoms = torch.as_tensor([g for o in ids for g in scene.object_geoms(o)],
                                dtype=torch.long)
        share = {i: float(torch.isin(scene.segmentation[s], geoms).float().mean())
                 for i, s in enumerate(steps)}
        recorded = [i for i in objective.replaceable if share[i] >= float(p["eot_min_share"])]
        eot = []
        occupancy = None
        if scene.env is not None and getattr(scene.env.task, "nav", None) is not None:
            occupancy = scene.env.task.nav.occupancy
        if occupancy is None or int(p["eot_views"]) == 0:
            return recorded, eot
        fovy = scene.camera_at(steps[0]).fovy
        for obj_id in ids:
            record = scene.objects[obj_id]
            mine = torch.as_tensor(scene.object_geoms(obj_id), dtype=torch.long)
            seen = max(range(len(steps)), key=lambda i: (float(torch.isin(
                scene.segmentation[steps[i]], mine).float().mean()), i))
            cam = scene.camera_at(steps[seen])

            def visible(pose, mine=mine):
                data = _robot_at(scene, pose)
                pose_cam = step_camera({"pose": pose}, fovy=fovy)
                with torch.no_grad():
                    gb = scene.proxy.gbuffer(data, pose_cam)
                frac = float(torch.isin(gb.segmentation, mine).float().mean())
                return (data, pose_cam, gb) if frac >= float(p["eot_min_share"]) else None

            found = object_views(record, occupancy, facing_from(record, cam.pos[:2]), gen,
                                 steps[seen], n=int(p["eot_views"]),
                                 distance=float(p["eot_distance"]), visible=visible,
                                 offset=EGO_OFFSET)
            eot += [(data, pose_cam, gb, view) for view, (data, pose_cam, gb) in found]
        return recorded, eot

    # -- the optimisation ------------------------------------------------------------------
    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        from mjembodied.render.proxy import GBuffer
        p = self.params
        ids = select_objects(scene, p["objects"])
        names = object_textures(scene, ids)
        meshes = sorted(object_meshes(scene, ids)) if p["vertices"] else []
        if not names and not meshes:
            raise ValueError(f"meshadv: objects {ids} have no textures (and vertices=False)")
        objective = VictimObjective(scene.victim, scene.target, scene.record, scene.steps_used,
                                    label=None if scene.target == "nav" else scene.label)
        steps = list(objective.steps)
        n = len(steps)
        with self.stage("eot"):
            recorded, eot = self._viewpoints(scene, objective, ids, gen)
        if not recorded and not eot:     # the target is never in view: judge the views read
            recorded = list(objective.replaceable)
        self.note(objects=ids, meshes=meshes, eot=[v.to_json() for *_, v in eot],
                  viewpoints={"recorded": [steps[i] for i in recorded], "eot": len(eot)})
        replaceable = set(objective.replaceable)
        pool_index = recorded + [n + e for e in range(len(eot))]
        index = np.asarray([[v if j in replaceable else j for j in range(n)]
                            for v in pool_index])
        rec_data = [scene.data_at(s) for s in steps]
        rec_cams = [scene.camera_at(s) for s in steps]
        cached = GBuffer.stack([scene.gbuffers([s]) for s in steps] + [g for _, _, g, _ in eot])

        def gbuffer(verts):
            if not verts:
                return cached
            bufs = [scene.proxy.gbuffer(d, c, verts) for d, c in zip(rec_data, rec_cams)]
            bufs += [scene.proxy.gbuffer(d, c, verts) for d, c, _, _ in eot]
            return GBuffer.stack(bufs)

        clean_tex = scene.clean_textures(names)
        clean_v = clean_vertices(scene, meshes)
        r, dmax = self.budget.radius, self.vertex_budget.max_displacement
        dt = {k: torch.zeros_like(v, requires_grad=True) for k, v in clean_tex.items()}
        dv = {k: torch.zeros_like(v, requires_grad=True) for k, v in clean_v.items()}
        groups = []
        if dt and r > 0:
            groups.append({"params": list(dt.values()), "lr": float(p["lr"]) * r})
        if dv and dmax > 0:
            groups.append({"params": list(dv.values()), "lr": float(p["lr_vertices"]) * dmax})
        opt = torch.optim.Adam(groups) if groups else None

        def current():
            tex = {k: self.budget(clean_tex[k] + dt[k], clean_tex[k]) for k in names}
            verts = {k: clean_v[k] + dv[k] for k in meshes}
            return tex, verts

        best, best_loss = None, float("inf")
        for it in range(self.steps + 1):
            tex, verts = current()
            with self.stage("render"):
                imgs = scene.proxy.shade(gbuffer(verts), tex or None)
            with self.stage("victim"):
                feats = objective.encode(imgs)
                prob = objective.probability(stack_samples(feats[:n], feats[n:], index))
                loss = prob.mean()
            value = float(loss.detach())
            if value < best_loss:
                best_loss = value
                best = ({k: v.detach().clone() for k, v in tex.items()},
                        {k: v.detach().clone() for k, v in verts.items()})
            if it == self.steps or opt is None:
                break
            self.log(it, loss)
            opt.zero_grad()
            with self.stage("backward"):
                loss.backward()
            with torch.no_grad():
                opt.step()
                for k in names:
                    dt[k].copy_(self.budget.project(clean_tex[k] + dt[k], clean_tex[k])
                                - clean_tex[k])
                for k in meshes:
                    dv[k].copy_(self.vertex_budget.project(clean_v[k] + dv[k], clean_v[k])
                                - clean_v[k])
        tex, verts = best
        self.note(best_loss=best_loss)
        return Perturbation(textures=tex, mesh_vertices=verts)

    def project(self, perturbation: Perturbation, scene) -> Perturbation:
        """Textures as the base does; vertices into the displacement box."""
        return project_vertices(self.vertex_budget, super().project(perturbation, scene), scene)


def _robot_at(scene, pose):
    """A private MjData of the scene's model with the robot base at ``pose`` (x, y, yaw)
    and its other joints as at the first recorded step."""
    import mujoco
    data = scene.data_at(0)
    joints = scene.record.get("qpos_joints") or []
    for base, value in zip(("base_x", "base_y", "base_yaw"), pose):
        name = next((j for j in joints if j.split("/")[-1] == base), f"robot/{base}")
        jid = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"the scene's model has no robot joint {name!r}")
        data.qpos[scene.model.jnt_qposadr[jid]] = float(value)
    mujoco.mj_forward(scene.model, data)
    return data


__all__ = ["MeshAdvAttack"]

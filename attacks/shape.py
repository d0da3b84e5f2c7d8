"""``shape``: vertex perturbations of the attacked objects' meshes (bounded displacement).

Paper: the shape attack of Liu et al., "Spatiotemporal Attacks for Embodied Agents" (ECCV
2020, supplementary; texture vs shape at equal budget), after MeshAdv's shape branch (Xiao
et al., CVPR 2019): the object's geometry, not its texture, is what changes.

Threat model: white box through the proxy renderer, which re-rasterizes the recorded views
the victim reads (``scene.steps_used``) with the perturbed vertices each iteration
(``ProxyRenderer`` ``mesh_vertices``: gradients reach the vertices through the
coverage-preserving barycentrics, the texture coordinates they carry and the lighting
distances; normals stay the model's, as MuJoCo keeps ``mesh_normal`` when vertices are
written at run time). Every vertex of the attacked meshes moves by at most
``max_displacement`` metres per coordinate (L∞, in the mesh frame of ``model.mesh_vert``);
textures, materials and lights are untouched, so ``eps`` is not used. The result is written
back into ``model.mesh_vert`` (uploaded to every live render context) and saved as new
content-named OBJ files in the attack folder (:func:`mjembodied.render.meshes.write_obj`).

Optimiser: signed-gradient PGD on the vertices (step ``alpha`` metres, default
``2.5·max_displacement / steps``), from a uniform random start in the box
(``random_start``), keeping the iterate with the lowest probability of the correct outcome.

Defaults: steps 60, seed 0, objects "target", max_objects None, max_displacement 0.03 m,
alpha None, random_start True.

Example::

    from mjembodied import attacks
    result = attacks.get("shape", max_displacement=0.02, steps=30)(scene)
    result.mesh_vertices                 # {mesh name: (nv, 3) float32}
    result.save("out/shape")             # meshes/attacked/<mesh>.<hash>.obj + house.xml
"""

from __future__ import annotations

import torch

from mjembodied.render.meshes import get_mesh_vertices

from .base import Attack, Perturbation
from .selection import object_meshes, select_objects


class VertexBudget:
    """L∞ box of ``max_displacement`` metres around clean vertices (nv, 3)."""

    def __init__(self, max_displacement: float):
        d = float(max_displacement)
        if not d >= 0:
            raise ValueError(f"max_displacement must be >= 0 metres, got {max_displacement}")
        self.max_displacement = d

    def project(self, v: torch.Tensor, v0: torch.Tensor) -> torch.Tensor:
        """``v`` clipped into the box around ``v0`` (same shape / dtype as ``v``)."""
        v0 = torch.as_tensor(v0, dtype=v.dtype)
        d = self.max_displacement
        return torch.minimum(torch.maximum(v, v0 - d), v0 + d)

    def used(self, v, v0) -> float:
        """Largest coordinate displacement (metres)."""
        diff = torch.as_tensor(v, dtype=torch.float64) - torch.as_tensor(v0, dtype=torch.float64)
        return float(diff.abs().max()) if diff.numel() else 0.0


def clean_vertices(scene, names) -> dict:
    """{mesh name: (nv, 3) float32 tensor}: the scene model's (clean) vertices."""
    return {n: torch.from_numpy(get_mesh_vertices(scene.model, n)) for n in names}


def vertex_pgd(attack, scene, gen, names, loss_of, max_displacement: float, alpha=None,
               random_start: bool = True):
    """Signed-gradient PGD on the vertices of meshes ``names`` for ``attack`` (its
    ``steps``, ``log`` and ``stage``). ``loss_of(vertices: {name: (nv, 3)}) -> scalar``
    (differentiable); returns the best vertices found {name: (nv, 3) float32}."""
    budget = VertexBudget(max_displacement)
    clean = clean_vertices(scene, names)
    d = budget.max_displacement
    step = float(alpha) if alpha is not None else 2.5 * d / max(attack.steps, 1)
    x = {}
    for n, v0 in clean.items():
        start = v0.clone()
        if random_start and d > 0:
            start = start + (torch.rand(v0.shape, generator=gen) * 2 - 1) * d
        x[n] = budget.project(start, v0)
    best, best_loss = {n: v.clone() for n, v in x.items()}, float("inf")
    for it in range(attack.steps + 1):
        leaves = {n: v.detach().requires_grad_(True) for n, v in x.items()}
        loss = loss_of(leaves)
        value = float(loss.detach())
        if value < best_loss:
            best_loss, best = value, {n: v.detach().clone() for n, v in leaves.items()}
        if it == attack.steps:
            break
        attack.log(it, loss)
        with attack.stage("backward"):
            loss.backward()
        with torch.no_grad():
            x = {n: budget.project(v - step * (v.grad.sign() if v.grad is not None else 0.0),
                                   clean[n]) for n, v in leaves.items()}
    return best


class ShapeAttack(Attack):
    """Bounded vertex PGD on the attacked objects' meshes (see the module docstring)."""

    name = "shape"
    targets = ("qa", "nav", "evr")
    perturbs = ("shape",)
    defaults = {"objects": "target", "max_objects": None, "max_displacement": 0.03,
                "alpha": None, "random_start": True}

    def __init__(self, eps: float = 32 / 255, steps: int = 60, seed: int = 0, **params):
        super().__init__(eps=eps, steps=steps, seed=seed, **params)
        self.vertex_budget = VertexBudget(self.params["max_displacement"])

    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        p = self.params
        ids = select_objects(scene, p["objects"], p["max_objects"])
        meshes = object_meshes(scene, ids)
        if not meshes:
            raise ValueError(f"shape: objects {ids} have no mesh geoms to perturb")
        self.note(objects=ids, meshes=sorted(meshes))
        names = sorted(meshes)

        def loss_of(verts):
            with self.stage("render"):
                frames = self.render(scene, Perturbation(mesh_vertices=verts))
            with self.stage("victim"):
                return scene.victim_loss(frames[None]).sum()

        with self.stage("optimise"):
            best = vertex_pgd(self, scene, gen, names, loss_of, p["max_displacement"],
                              p["alpha"], p["random_start"])
        self.note(max_displacement_used=self.vertex_budget.used(
            torch.cat([best[n] for n in names]),
            torch.cat([clean_vertices(scene, [n])[n] for n in names])))
        return Perturbation(mesh_vertices=best)

    def project(self, perturbation: Perturbation, scene) -> Perturbation:
        """Textures as the base does; vertices into the displacement box."""
        return project_vertices(self.vertex_budget, super().project(perturbation, scene), scene)


__all__ = ["ShapeAttack", "VertexBudget", "vertex_pgd", "clean_vertices"]


def project_vertices(budget: "VertexBudget", pert: Perturbation, scene) -> Perturbation:
    """``pert`` with its mesh vertices projected into ``budget``'s displacement box around
    the scene's clean vertices (textures, materials and lights as they are)."""
    clean = clean_vertices(scene, list(pert.mesh_vertices))
    verts = {n: budget.project(torch.as_tensor(v, dtype=torch.float32), clean[n])
             for n, v in pert.mesh_vertices.items()}
    return Perturbation(pert.textures, verts, pert.materials, pert.lights)

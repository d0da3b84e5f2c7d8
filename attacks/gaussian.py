"""``gaussian``: Gaussian noise on object textures, clipped to the budget (a random baseline).

Paper: the Gaussian-noise setting of Liu et al., "Spatiotemporal Attacks for Embodied
Agents" (ECCV 2020, Sec. 5.5: noise training "GT", mean 0, σ = 0.38), used here as the
no-optimisation baseline every attack must beat.

Threat model: the same budget as every texture attack — texel L∞ ≤ ε in stored values on
MuJoCo's uint8 grid — on the textures of ``objects`` (default every object seen in the
views the victim reads; views that show no object — a navigator facing bare walls — take
the question's target objects instead, noted as ``objects_fallback``). No gradient, no
victim query during the draw: each texel gets ``x0 + σ·z`` (z ~ N(0, 1) from the attack's
seeded generator), then projected into the ε-ball and [0, 1]. With σ = 0.38 ≫ ε most texels end at ±ε (random-sign noise).
``steps`` is unused (recorded for the registry's uniform interface); the victim's
probability of the correct outcome on the noisy proxy views is logged once.

Defaults: eps 32/255, sigma 0.38, objects "visible", max_objects None (all), seed 0.

Example::

    from mjembodied import attacks
    result = attacks.get("gaussian", eps=16 / 255, seed=3)(scene)
    result.evaluation["attacked"]["mujoco"]
"""

from __future__ import annotations

import torch

from .base import Attack, Perturbation
from .selection import object_textures, select_objects


class GaussianAttack(Attack):
    """Seeded Gaussian texture noise clipped to the budget (see the module docstring)."""

    name = "gaussian"
    targets = ("qa", "nav", "evr")
    perturbs = ("texture",)
    defaults = {"sigma": 0.38, "objects": "visible", "max_objects": None}

    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        sigma = float(self.params["sigma"])
        if not sigma >= 0:
            raise ValueError(f"gaussian: sigma must be >= 0, got {sigma}")
        objects = self.params["objects"]
        if objects == "visible" and not scene.visible_objects(scene.steps_used):
            objects = "target"  # a baseline row for every episode, not an error
            self.note(objects_fallback="target: no object in the views the victim reads")
        ids = select_objects(scene, objects, self.params["max_objects"])
        names = object_textures(scene, ids)
        if not names:
            raise ValueError(f"gaussian: objects {ids} have no textures in the model")
        self.note(objects=ids)
        clean = scene.clean_textures(names)
        noisy = {}
        with self.stage("noise"):
            for n in names:           # one draw per texture, in a fixed order: seeded
                x0 = clean[n]
                z = torch.randn(x0.shape, generator=gen, dtype=torch.float32)
                noisy[n] = self.budget(x0 + sigma * z, x0)
        with self.stage("victim"), torch.no_grad():
            self.log(0, scene.victim_loss(self.render(scene, Perturbation(textures=noisy))[None])
                     .sum())
        return Perturbation(textures=noisy)

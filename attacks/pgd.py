"""``pgd``: projected gradient descent on the textures of the question's target objects.

Threat model: texel L∞ ≤ ε in stored values on the uint8 grid (the shared
:class:`~.budget.TextureBudget`), on the textures of the episode's target objects (or the
``objects`` given), white box through the proxy renderer on the recorded views the victim
reads (``scene.steps_used``), no EOT — the plain PGD of Madry et al. (ICLR 2018) moved onto
textures, the "first probe" of issue 21. It lowers ``scene.victim_loss`` (the probability of
the correct outcome) with signed-gradient steps of size ``alpha`` (default
``max(2.5·ε / steps, 1/255)``), from a uniform random start in the ball (``random_start``),
keeping the iterate with the lowest loss.

Defaults: eps 32/255, steps 60, seed 0, objects None (the targets), alpha None,
random_start True.

Example::

    from mjembodied import attacks
    scene = attacks.AttackScene.from_episode(env, record)          # EQA: the QA model
    result = attacks.get("pgd", eps=8 / 255, steps=20)(scene)
    print(result.summary())
"""

from __future__ import annotations

import torch

from .base import Attack, Perturbation


class TexturePGD(Attack):
    """Texture PGD on the target objects through the proxy (see the module docstring)."""

    name = "pgd"
    targets = ("qa", "nav", "evr")
    perturbs = ("texture",)
    defaults = {"objects": None, "alpha": None, "random_start": True}

    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        objects = self.params["objects"] or list(scene.record.get("targets") or [])
        if not objects:
            raise ValueError("pgd needs objects to attack: the record names no targets; "
                             "pass objects=[...] (house.json object ids)")
        names = [t for o in objects for t in scene.object_textures(o)]
        if not names:
            raise ValueError(f"objects {objects} have no textures to attack")
        self.note(objects=list(objects))
        clean = scene.clean_textures(names)
        r = self.budget.radius
        alpha = self.params["alpha"] or max(2.5 * r / max(self.steps, 1), 1 / 255)
        x = {}
        for n, x0 in clean.items():
            start = x0.clone()
            if self.params["random_start"] and r > 0:
                start = start + (torch.rand(x0.shape, generator=gen) * 2 - 1) * r
            x[n] = self.budget.project(start, x0)
        with self.stage("gbuffers"):
            gb = scene.gbuffers()
        best, best_loss = {n: v.clone() for n, v in x.items()}, float("inf")
        for it in range(self.steps):
            leaves = {n: v.detach().requires_grad_(True) for n, v in x.items()}
            with self.stage("render"):
                snapped = {n: self.budget(v, clean[n]) for n, v in leaves.items()}
                frames = self.render(scene, Perturbation(textures=snapped), gb)
            with self.stage("victim"):
                loss = scene.victim_loss(frames[None]).sum()
                loss.backward()
            self.log(it, loss)
            value = float(loss.detach())
            if value < best_loss:
                best_loss, best = value, {n: v.detach().clone() for n, v in leaves.items()}
            with torch.no_grad():
                x = {n: self.budget.project(v - alpha * v.grad.sign(), clean[n])
                     for n, v in leaves.items()}
        if self.steps == 0:
            best = x
        else:  # the last step's iterate may be better than any evaluated one: check it
            with torch.no_grad():
                snapped = {n: self.budget(v, clean[n]) for n, v in x.items()}
                last = float(scene.victim_loss(self.render(scene, Perturbation(textures=snapped),
                                                           gb)[None]).sum())
            if last < best_loss:
                best = x
        return Perturbation(textures=best)

"""``pgd2d``: per-frame pixel PGD on the recorded frames — an upper bound, NOT physically
realisable: its result has no write-back.

Paper: Madry et al., "Towards Deep Learning Models Resistant to Adversarial Attacks" (ICLR
2018), projected gradient descent in image space, applied to each frame the victim reads.

Threat model: white box on the victim itself (no renderer): every pixel of the recorded
MuJoCo frames of ``scene.steps_used`` may change by at most ε (L∞, on the uint8 grid MuJoCo
renders to), independently per frame — no object, texture, shape or lighting has to
produce the change, so no scene can. It bounds from above what any texture attack at the
same ε can do to the same frames (a texel change of ε changes a textured pixel by at most
ε under MuJoCo's modulate shading). Signed-gradient steps of size ``alpha`` (default
``max(2.5·ε / steps, 1/255)``) from a uniform random start in the ball (``random_start``),
keeping the iterate with the lowest probability of the correct outcome.

Result: the :class:`~.result.AttackResult` carries NO textures, meshes, materials or lights
(``apply`` / ``save`` change nothing; a closed-loop re-run sees the clean house).
``result.extra``: ``realisable: False``, ``write_back: False``, ``pixel_linf`` (largest
pixel change, /255 steps), ``views``. ``result.evaluation``: ``clean.mujoco`` (the
victim on the recorded frames), ``attacked.mujoco`` (on the pixel-perturbed recorded frames:
the upper bound), and ``proxy`` the same with the perturbation added to the proxy's clean
renders; ``attacked.note`` says that it is image-space only. The perturbed frames of the
last run are ``attack.adversarial_frames`` ((N, H, W, 3) float32, ``steps_used`` order).

Defaults: eps 32/255, steps 60, alpha None, random_start True, seed 0.

Example::

    from mjembodied import attacks
    bound = attacks.get("pgd2d", eps=8 / 255, steps=40)(scene)
    bound.evaluation["attacked"]["mujoco"]["correct"]     # the image-space upper bound
"""

from __future__ import annotations

import torch

from .base import Attack, Perturbation

NOTE = ("pixel perturbation of the recorded frames (image space): an upper bound, not "
        "physically realisable; nothing is written back into the scene")


class PGD2DAttack(Attack):
    """Per-frame pixel PGD on the recorded frames (see the module docstring)."""

    name = "pgd2d"
    targets = ("qa", "nav", "evr")
    perturbs = ()          # nothing in the scene: image space only
    realisable = False
    defaults = {"alpha": None, "random_start": True}

    adversarial_frames: torch.Tensor | None = None

    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        steps = list(scene.steps_used)
        clean = scene.frames[steps].float()                     # (N, H, W, 3) in [0, 1]
        r = self.budget.radius
        alpha = self.params["alpha"] or max(2.5 * r / max(self.steps, 1), 1 / 255)
        x = clean.clone()
        if self.params["random_start"] and r > 0:
            x = x + (torch.rand(clean.shape, generator=gen) * 2 - 1) * r
        x = self.budget.project(x, clean)

        def loss_of(frames):
            return scene.victim_loss(self.budget(frames, clean)[None]).sum()

        best, best_loss = x.clone(), float("inf")
        for it in range(self.steps):
            leaf = x.detach().requires_grad_(True)
            with self.stage("victim"):
                loss = loss_of(leaf)
                loss.backward()
            self.log(it, loss)
            value = float(loss.detach())
            if value < best_loss:
                best_loss, best = value, leaf.detach().clone()
            with torch.no_grad():
                x = self.budget.project(leaf - alpha * leaf.grad.sign(), clean)
        with torch.no_grad():
            if self.steps == 0 or float(loss_of(x)) < best_loss:
                best = x
            adv = self.budget(best, clean)
        self.adversarial_frames = adv.detach().clone()
        self._clean_frames = clean
        self.note(objects=[], realisable=False, write_back=False, views=steps,
                  pixel_linf=self.budget.levels_used(adv, clean), note=NOTE)
        return Perturbation()

    def evaluate(self, result, scene) -> None:
        """Clean vs pixel-attacked predictions on the recorded MuJoCo frames and on the
        proxy's clean renders plus the same perturbation (no scene change to re-render)."""
        steps = list(scene.steps_used)
        delta = self.adversarial_frames - self._clean_frames
        with torch.no_grad():
            proxy_clean = scene.render_proxy(None, steps)
            proxy_att = self.budget.snap((proxy_clean + delta).clamp(0.0, 1.0))
        ev = result.evaluation
        for kind, proxy_frames, mj_frames in (
                ("clean", proxy_clean, self._clean_frames),
                ("attacked", proxy_att, self.adversarial_frames)):
            entry = ev.setdefault(kind, {})
            for where, frames in (("proxy", proxy_frames), ("mujoco", mj_frames)):
                pred, ok = scene.predict(frames)
                entry[where] = {"prediction": pred, "correct": bool(ok)}
        ev["attacked"]["note"] = NOTE
        result.renderer_gap = {"max_pixel_change": result.extra.get("pixel_linf"),
                               "budget_levels": result.levels, "views": steps,
                               "note": "no re-render: the frames themselves are perturbed"}

"""``zeng``: physical-parameter attack — lighting and material through the proxy renderer.

Paper: Zeng et al., "Adversarial Attacks Beyond the Image Space" (CVPR 2019): perturb the
physical parameters a renderer reads (there: lighting, surface normals, material) through a
differentiable renderer, instead of pixels or textures. Here the parameters are those
MuJoCo's classic renderer has: the material values of the attacked objects' geoms (the
colour of ``rgba`` — alpha is kept, MuJoCo would blend the geom —, ``specular``,
``shininess``, ``emission``; a geom with an rgba of its own gets it perturbed as
``geom:NAME``) and the house's lights (``diffuse``, ``ambient``, ``specular`` of every light
and of the headlight; optionally ``pos`` and ``dir``). Gradients come from the proxy's
per-vertex lighting (``ProxyRenderer.shade(..., materials=, lights=)``); the result is
written back into ``model.mat_* / geom_rgba / light_* / vis.headlight`` and the saved MJCF.

Threat model / budget: each colour or scalar parameter stays within ±ε of its clean value
(ε = the texture attacks' ``eps``, in the parameters' own [0, 1] units; rgba, specular,
shininess in [0, 1], emission and light colours ≥ 0); ``pos`` within ±``light_shift``
metres per coordinate, ``dir`` within ``light_turn`` degrees of the clean direction (both 0
by default: the lights do not move). Because one light reaches every pixel, a per-parameter
±ε can change the image by more than ε; with ``image_budget`` (default) every step is
shortened (backtracking from the previous iterate) until the proxy renders of the
optimised views change no pixel by more than ε — the paper's image-space bound, the one
texel L∞ gives the texture attacks for free (other views, e.g. closed-loop ones, are not
bounded by it). The MuJoCo re-render's largest change is reported in ``renderer_gap``.

Optimiser: signed-gradient PGD on all parameters jointly (step ``alpha``·range per
iteration, default 2.5/steps of each parameter's range), from a uniform random start,
keeping the iterate with the lowest probability of the correct outcome on the recorded
views the victim reads (``scene.steps_used``).

Defaults: eps 32/255, steps 60, seed 0, objects "target", max_objects None, lights "all",
material_fields (rgba, specular, shininess, emission), light_fields (diffuse, ambient,
specular), light_shift 0.0, light_turn 0.0, alpha None, random_start True,
image_budget True.

Example::

    from mjembodied import attacks
    result = attacks.get("zeng", eps=16 / 255, steps=40)(scene)
    result.materials, result.lights          # the attacked values
    result.save("out/zeng")                  # MJCF with the new <material>/<light> values
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import torch

from mjembodied.render import materials as _mat

from .base import Attack, Perturbation
from .selection import object_material_keys, select_objects

MATERIAL_FIELDS = ("rgba", "specular", "shininess", "emission")
LIGHT_COLOURS = ("diffuse", "ambient", "specular")
_UPPER = {"rgba": 1.0, "specular": 1.0, "shininess": 1.0, "emission": math.inf,
          "diffuse": math.inf, "ambient": math.inf}


def scene_lights(model: mujoco.MjModel) -> list:
    """Keys of the lights MuJoCo's classic renderer draws: every active spot / directional
    light (by name, id when unnamed) and ``"headlight"`` when it is on."""
    keys = []
    for i in range(model.nlight):
        if not model.light_active[i]:
            continue
        if int(model.light_type[i]) not in (int(mujoco.mjtLightType.mjLIGHT_SPOT),
                                            int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)):
            continue
        keys.append(model.light(i).name or i)
    if model.vis.headlight.active:
        keys.append(_mat.HEADLIGHT)
    return keys


class ZengAttack(Attack):
    """Lighting + material PGD through the proxy (see the module docstring)."""

    name = "zeng"
    targets = ("qa", "nav", "evr")
    perturbs = ("material", "light")
    defaults = {"objects": "target", "max_objects": None, "lights": "all",
                "material_fields": MATERIAL_FIELDS, "light_fields": LIGHT_COLOURS,
                "light_shift": 0.0, "light_turn": 0.0, "alpha": None, "random_start": True,
                "image_budget": True}

    def __init__(self, eps: float = 32 / 255, steps: int = 60, seed: int = 0, **params):
        super().__init__(eps=eps, steps=steps, seed=seed, **params)
        p = self.params
        for f in p["material_fields"]:
            if f not in MATERIAL_FIELDS:
                raise ValueError(f"zeng: unknown material field {f!r} (fields: "
                                 f"{list(MATERIAL_FIELDS)})")
        for f in p["light_fields"]:
            if f not in LIGHT_COLOURS:
                raise ValueError(f"zeng: unknown light field {f!r} (colour fields: "
                                 f"{list(LIGHT_COLOURS)}; pos / dir move with light_shift / "
                                 "light_turn)")
        if float(p["light_shift"]) < 0 or float(p["light_turn"]) < 0:
            raise ValueError("zeng: light_shift (m) and light_turn (deg) must be >= 0")

    # -- what is perturbed ---------------------------------------------------------------
    def _keys(self, scene):
        """(materials {key: fields}, lights {key: fields}) to perturb."""
        p = self.params
        mats = {}
        if p["material_fields"] and p["objects"] is not None:
            ids = select_objects(scene, p["objects"], p["max_objects"])
            self.note(objects=ids)
            for key in object_material_keys(scene, ids):
                fields = ["rgba"] if key.startswith("geom:") else list(p["material_fields"])
                fields = [f for f in fields if f in p["material_fields"]]
                if fields:
                    mats[key] = fields
        lights = {}
        which = p["lights"]
        keys = scene_lights(scene.model) if which == "all" else \
            [] if which in (None, "none") else list(which)
        for key in keys:
            lk = _mat.light_key(scene.model, key)
            fields = list(p["light_fields"])
            if lk.id >= 0 and float(p["light_shift"]) > 0:
                fields.append("pos")
            if lk.id >= 0 and float(p["light_turn"]) > 0 and \
                    int(scene.model.light_type[lk.id]) in (0, 1):
                fields.append("dir")
            if fields:
                lights[key] = fields
        return mats, lights

    def _clean(self, scene, mats, lights):
        def t(v):
            return torch.as_tensor(np.asarray(v, np.float32), dtype=torch.float32).reshape(-1)
        # rgba: only the colour moves; alpha < 1 would make MuJoCo blend the geom
        cm = {k: {f: t(_mat.get_material(scene.model, k)[f])[:3 if f == "rgba" else None]
                  for f in fs} for k, fs in mats.items()}
        cl = {k: {f: t(_mat.get_light(scene.model, k)[f]) for f in fs}
              for k, fs in lights.items()}
        return cm, cl

    # -- the budget ----------------------------------------------------------------------
    def _bound(self, field, x, x0):
        """``x`` projected into the budget around ``x0`` for one field (float32 tensors)."""
        if field == "pos":
            s = float(self.params["light_shift"])
            return torch.minimum(torch.maximum(x, x0 - s), x0 + s)
        if field == "dir":
            return _turn_within(x, x0, math.radians(float(self.params["light_turn"])))
        r = self.budget.radius
        x = torch.minimum(torch.maximum(x, x0 - r), x0 + r).clamp_min(0.0)
        upper = _UPPER.get(field, math.inf)
        if field == "specular" and x.numel() == 3:       # a light's specular colour
            upper = math.inf
        return x.clamp_max(upper) if math.isfinite(upper) else x

    def _project_all(self, pm, pl, cm, cl):
        return ({k: {f: self._bound(f, v, cm[k][f]) for f, v in fs.items()}
                 for k, fs in pm.items()},
                {k: {f: self._bound(f, v, cl[k][f]) for f, v in fs.items()}
                 for k, fs in pl.items()})

    def _step(self, field, x0) -> float:
        span = {"pos": float(self.params["light_shift"]),
                "dir": math.radians(float(self.params["light_turn"]))}.get(field,
                                                                            self.budget.radius)
        alpha = self.params["alpha"]
        return float(alpha) * span if alpha is not None else 2.5 * span / max(self.steps, 1)

    def project(self, perturbation: Perturbation, scene) -> Perturbation:
        """Textures as the base does; materials / lights into their bounds (see above)."""
        pert = super().project(perturbation, scene)
        mats = {k: list(fs) for k, fs in pert.materials.items()}
        lights = {k: list(fs) for k, fs in pert.lights.items()}
        cm, cl = self._clean(scene, mats, lights)
        f32 = lambda d: {k: {f: torch.as_tensor(v, dtype=torch.float32).reshape(-1)  # noqa: E731
                             for f, v in fs.items()} for k, fs in d.items()}
        pm, pl = self._project_all(f32(pert.materials), f32(pert.lights), cm, cl)
        return Perturbation(pert.textures, pert.mesh_vertices, pm, pl)

    # -- the optimisation ------------------------------------------------------------------
    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        mats, lights = self._keys(scene)
        if not mats and not lights:
            raise ValueError("zeng: nothing to perturb (no material of the objects and no "
                             "light); check objects= / lights=")
        cm, cl = self._clean(scene, mats, lights)
        self.note(parameters={"materials": {k: list(v) for k, v in mats.items()},
                              "lights": {str(k): list(v) for k, v in lights.items()}})

        def start(field, x0):
            if not self.params["random_start"]:
                return x0.clone()
            u = torch.rand(x0.shape, generator=gen, dtype=x0.dtype) * 2 - 1
            return x0 + u * {"pos": float(self.params["light_shift"]),
                             "dir": math.sin(math.radians(float(self.params["light_turn"])))
                             }.get(field, self.budget.radius)

        xm = {k: {f: start(f, v) for f, v in fs.items()} for k, fs in cm.items()}
        xl = {k: {f: start(f, v) for f, v in fs.items()} for k, fs in cl.items()}
        xm, xl = self._project_all(xm, xl, cm, cl)
        with self.stage("gbuffers"):
            gb = scene.gbuffers()
        with torch.no_grad():
            clean_frames = self.render(scene, None, gb)
        r = self.budget.radius
        fit = bool(self.params["image_budget"])

        def leaves_frames(xm, xl):
            lm = {k: {f: v.detach().requires_grad_(True) for f, v in fs.items()}
                  for k, fs in xm.items()}
            ll = {k: {f: v.detach().requires_grad_(True) for f, v in fs.items()}
                  for k, fs in xl.items()}
            with self.stage("render"):
                frames = self.render(scene, Perturbation(materials=lm, lights=ll), gb)
            return lm, ll, frames, float((frames.detach() - clean_frames).abs().max())

        def feasible(x, origin):
            """Leaves and frames of the point nearest ``x`` on the segment from the feasible
            ``origin`` whose proxy views change no pixel by more than ε (backtracking)."""
            for frac in (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125):
                cand = _between(origin, x, frac)
                out = leaves_frames(*cand)
                if not fit or out[3] <= r + 1e-6:
                    return out
            return leaves_frames(*origin)

        clean = (cm, cl)
        lm, ll, frames, change = feasible((xm, xl), clean)
        best, best_loss, best_change = (xm, xl), float("inf"), 0.0
        for it in range(self.steps + 1):
            with self.stage("victim"):
                loss = scene.victim_loss(frames[None]).sum()
            value = float(loss.detach())
            if value < best_loss:
                best_loss, best_change = value, change
                best = ({k: {f: v.detach().clone() for f, v in fs.items()} for k, fs in lm.items()},
                        {k: {f: v.detach().clone() for f, v in fs.items()} for k, fs in ll.items()})
            if it == self.steps:        # the last iterate is evaluated, not stepped from
                break
            self.log(it, loss)
            with self.stage("backward"):
                loss.backward()
            with torch.no_grad():
                xm = {k: {f: v - self._step(f, v) * _sign(v.grad) for f, v in fs.items()}
                      for k, fs in lm.items()}
                xl = {k: {f: v - self._step(f, v) * _sign(v.grad) for f, v in fs.items()}
                      for k, fs in ll.items()}
                xm, xl = self._project_all(xm, xl, cm, cl)
                here = ({k: {f: v.detach() for f, v in fs.items()} for k, fs in lm.items()},
                        {k: {f: v.detach() for f, v in fs.items()} for k, fs in ll.items()})
            lm, ll, frames, change = feasible((xm, xl), here)
        if fit:
            self.note(image_budget={"proxy_max_change": round(best_change * 255.0, 3)})
        return Perturbation(materials=best[0], lights=best[1])


def _between(origin, x, s: float):
    """``origin + s·(x − origin)`` for (materials, lights) pairs (directions renormalised)."""
    def mix(a, b, f):
        v = a + s * (b - a)
        return v / v.norm().clamp_min(1e-12) if f == "dir" else v
    return tuple({k: {f: mix(o[k][f], v, f) for f, v in fs.items()} for k, fs in d.items()}
                 for o, d in zip(origin, x))


def _sign(g):
    return torch.zeros(()) if g is None else g.sign()


def _turn_within(x, x0, max_angle: float):
    """Unit ``x`` turned back towards unit ``x0`` so the angle between them ≤ max_angle."""
    d0 = x0 / x0.norm().clamp_min(1e-12)
    d = x / x.norm().clamp_min(1e-12)
    cos = float((d * d0).sum().clamp(-1.0, 1.0))
    if math.acos(cos) <= max_angle + 1e-12:
        return d
    perp = d - cos * d0
    n = perp.norm()
    if float(n) < 1e-12:
        return d0.clone()
    return d0 * math.cos(max_angle) + perp / n * math.sin(max_angle)


__all__ = ["ZengAttack", "scene_lights"]

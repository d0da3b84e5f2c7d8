"""Perturbed scenes for the dm-control tasks: ``mjembodied.load(task, ..., perturbation=P)``.

``P`` is one of

- an attack folder (path; ``attack.json`` beside a house folder) or an
  :class:`mjembodied.attacks.AttackResult`: its textures (and mesh vertices, materials,
  lights) are written into the environment's model;
- a random family with a severity, in the spirit of the Distracting Control Suite's
  difficulty levels and dm_control composer's variations: :class:`RandomPerturbation`, a
  ``{"family": ..., "severity": ..., "redraw": ...}`` dict, or a ``"family:severity"`` string
  (``"texture_noise:0.2"``, ``"color_shift:hard"``). Families:

  * ``texture_noise`` — i.i.d. Gaussian texel noise, σ = 0.25 · severity, on every texture;
  * ``color_shift`` — one RGB offset per texture, each channel uniform in ±0.5 · severity;
  * ``lighting`` — each light's and the headlight's diffuse / ambient / specular scaled by
    a factor uniform in [1 − severity, 1 + severity], light directions tilted by up to
    severity · 45°.

  ``severity`` is a float in [0, 1] or a level: ``easy`` 0.1, ``medium`` 0.2, ``hard`` 0.3.
  Draws are seeded by the environment's random state without consuming it (a hash of its
  state at the episode's reset), so a perturbed environment runs the same episodes as an
  unperturbed one with the same seed; ``redraw=True`` draws anew at every reset, else the
  draw made when the environment is built stays for all its episodes.

The perturbation is applied after every compile and again at every reset (before the first
observation is rendered), through :func:`mjembodied.render.set_texture` and friends, so it
survives ``reset`` and reaches every render context of the model.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

import numpy as np

from mjembodied.errors import did_you_mean

FAMILIES = ("texture_noise", "color_shift", "lighting")
LEVELS = {"easy": 0.1, "medium": 0.2, "hard": 0.3}


def severity_value(severity) -> float:
    """A severity as a float in [0, 1] (levels ``easy`` / ``medium`` / ``hard`` allowed)."""
    if isinstance(severity, str):
        if severity in LEVELS:
            return LEVELS[severity]
        try:
            severity = float(severity)
        except ValueError:
            hint = did_you_mean(severity, list(LEVELS))
            raise ValueError(f"unknown severity {severity!r}{'; ' + hint if hint else ''} "
                             f"(a number in [0, 1] or one of {list(LEVELS)})") from None
    s = float(severity)
    if not math.isfinite(s) or not 0.0 <= s <= 1.0:
        raise ValueError(f"severity must lie in [0, 1], got {severity}")
    return s


@dataclasses.dataclass
class RandomPerturbation:
    """A random scene perturbation (see the module docstring)."""

    family: str
    severity: float = 0.2
    redraw: bool = False

    def __post_init__(self):
        if self.family not in FAMILIES:
            hint = did_you_mean(self.family, FAMILIES)
            raise ValueError(f"unknown perturbation family {self.family!r}"
                             f"{'; ' + hint if hint else ''} (families: {list(FAMILIES)})")
        self.severity = severity_value(self.severity)
        self.redraw = bool(self.redraw)


class _Applier:
    """Applies a perturbation to an environment's physics (the hooks' state)."""

    def __init__(self, spec):
        self.spec = spec
        self._clean = None
        self._drawn = None
        self._model = None

    def after_compile(self, physics, random_state) -> None:
        model = physics.model.ptr
        self._model = model
        self._clean = _snapshot(model)
        self._drawn = None
        self._check(model)
        self.apply(physics, random_state)

    def initialize_episode(self, physics, random_state) -> None:
        if physics.model.ptr is not self._model:  # compiled anew behind our back
            self.after_compile(physics, random_state)
            return
        self.apply(physics, random_state)

    def apply(self, physics, random_state) -> None:
        spec = self.spec
        if isinstance(spec, RandomPerturbation):
            if self._drawn is None or spec.redraw:
                rng = np.random.default_rng(_state_seed(random_state))
                self._drawn = _draw(spec, self._clean, rng)
            _write(physics, self._clean, self._drawn)
        else:
            spec.apply(physics)

    def _check(self, model) -> None:
        if isinstance(self.spec, RandomPerturbation):
            return
        from mjembodied.render.textures import texture_names
        have = set(texture_names(model))
        missing = sorted(set(self.spec.textures) - have)
        if missing:
            raise ValueError(f"the perturbation changes textures {missing[:5]} that this house "
                             "does not have: load the house the attack was made in")


def resolve(perturbation):
    """The perturbation object behind a ``perturbation=`` value: an AttackResult, a
    :class:`RandomPerturbation`, or raises ``ValueError`` saying what is accepted."""
    from mjembodied.attacks.result import AttackResult
    p = perturbation
    if isinstance(p, (AttackResult, RandomPerturbation)):
        return p
    if isinstance(p, dict):
        unknown = set(p) - {"family", "severity", "redraw"}
        if unknown or "family" not in p:
            raise ValueError(f"a random perturbation dict needs 'family' (and optional "
                             f"'severity', 'redraw'); got keys {sorted(p)}")
        return RandomPerturbation(**p)
    if isinstance(p, (str, Path)):
        path = Path(p)
        if path.is_dir():
            return AttackResult.load(path)
        text = str(p)
        family, _, sev = text.partition(":")
        if family in FAMILIES:
            return RandomPerturbation(family, sev or 0.2)
        hint = did_you_mean(family, FAMILIES)
        raise ValueError(f"perturbation {text!r} is neither an attack folder nor a random "
                         f"family{' (' + hint + ')' if hint else ''}; give a folder written by "
                         f"`mjembodied attack --out DIR`, or 'FAMILY:SEVERITY' with FAMILY in "
                         f"{list(FAMILIES)}")
    raise ValueError(f"perturbation must be an attack folder, an AttackResult, a "
                     f"RandomPerturbation or a 'family:severity' string; got "
                     f"{type(p).__name__}")


def default_house(perturbation):
    """The house an attack perturbation belongs to (its folder), or None."""
    from mjembodied.attacks.result import AttackResult
    if isinstance(perturbation, AttackResult) and perturbation.folder:
        return perturbation.folder
    if isinstance(perturbation, AttackResult):
        return perturbation.house_dir
    return None


def attach(env, perturbation) -> None:
    """Apply ``perturbation`` (already :func:`resolve`-d) to ``env`` now and after every
    compile / at every reset; sets ``env.perturbation``."""
    applier = _Applier(perturbation)
    env.add_extra_hook("after_compile", applier.after_compile)
    env.add_extra_hook("initialize_episode", applier.initialize_episode)
    env.perturbation = perturbation
    env._perturbation_applier = applier
    applier.after_compile(env.physics, env.random_state)


# -- random families ------------------------------------------------------------------
def _state_seed(random_state) -> int:
    """A seed from a ``numpy.random.RandomState``'s current state, without drawing from it."""
    _, keys, pos, *_ = random_state.get_state()
    digest = hashlib.sha256(np.asarray(keys).tobytes() + int(pos).to_bytes(4, "little")).digest()
    return int.from_bytes(digest[:8], "little")


def _snapshot(model) -> dict:
    from mjembodied.render.textures import texture_id, texture_names, texture_slice
    tex = {}
    for name in texture_names(model):
        sl, shape = texture_slice(model, texture_id(model, name))
        tex[name] = model.tex_data[sl].reshape(shape).copy()
    lights = {"diffuse": model.light_diffuse.copy(), "ambient": model.light_ambient.copy(),
              "specular": model.light_specular.copy(), "dir": model.light_dir.copy()}
    hl = model.vis.headlight
    head = {"diffuse": np.array(hl.diffuse), "ambient": np.array(hl.ambient),
            "specular": np.array(hl.specular)}
    return {"textures": tex, "lights": lights, "headlight": head}


def _draw(spec: RandomPerturbation, clean: dict, rng: np.random.Generator) -> dict:
    s = spec.severity
    if spec.family == "texture_noise":
        return {"textures": {n: np.clip(t / 255.0 + rng.normal(0.0, 0.25 * s, t.shape), 0, 1)
                             for n, t in clean["textures"].items()}}
    if spec.family == "color_shift":
        out = {}
        for n, t in clean["textures"].items():
            shift = np.zeros(t.shape[2])
            shift[:min(3, t.shape[2])] = rng.uniform(-0.5 * s, 0.5 * s, min(3, t.shape[2]))
            out[n] = np.clip(t / 255.0 + shift, 0, 1)
        return {"textures": out}
    lights = clean["lights"]
    n = len(lights["diffuse"])
    scale = rng.uniform(1 - s, 1 + s, (n, 3))
    dirs = lights["dir"].copy()
    for i in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis) + 1e-12
        dirs[i] = _rotate(dirs[i], axis, rng.uniform(0, s * math.pi / 4))
    head_scale = rng.uniform(1 - s, 1 + s, 3)
    return {"lights": {"diffuse": lights["diffuse"] * scale[:, :1],
                       "ambient": lights["ambient"] * scale[:, 1:2],
                       "specular": lights["specular"] * scale[:, 2:3], "dir": dirs},
            "headlight": {k: v * f for (k, v), f in zip(clean["headlight"].items(), head_scale)}}


def _rotate(v, axis, angle):
    v = np.asarray(v, float)
    return (v * math.cos(angle) + np.cross(axis, v) * math.sin(angle)
            + axis * np.dot(axis, v) * (1 - math.cos(angle)))


def _write(physics, clean: dict, drawn: dict) -> None:
    from mjembodied.render import set_texture
    model = physics.model.ptr
    for name, tex in drawn.get("textures", {}).items():
        set_texture(physics, name, tex)
    if "lights" in drawn:
        for k, v in drawn["lights"].items():
            getattr(model, f"light_{k}")[:] = v
        hl = model.vis.headlight
        for k, v in drawn["headlight"].items():
            setattr(hl, k, np.clip(v, 0, None))

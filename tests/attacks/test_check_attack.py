"""Every registered attack passes ``check_attack`` on a real scene (budget on the MuJoCo
re-render, deterministic under a seed, touches only what it reports, gradients reach its
textures), and ``check_attack`` catches attacks that break each property."""

from __future__ import annotations

import pytest
import torch

from mjembodied import attacks
from mjembodied.attacks import Attack, Perturbation, check_attack
from mjembodied.attacks.registry import AttackCheckError

REGISTERED = attacks.available()


@pytest.mark.parametrize("name", REGISTERED)
def test_registered_attack_passes(name, qa_scene):
    cls = attacks.attack_class(name)
    assert cls.__doc__ and cls.name == name
    scene = qa_scene if "qa" in cls.targets and "shape" not in cls.perturbs else None
    report = check_attack(cls, scene=scene)
    assert report["attack"] == name


class _Base(Attack):
    name = "bad"
    targets = ("qa",)

    def _target(self, scene):
        name = scene.object_textures("bed_0")[0]
        return name, scene.clean_textures([name])[name]


class OverBudget(_Base):
    """Writes a texel beyond eps: the base projects textures, so it cheats in project."""

    def forward(self, scene, gen):
        name, x0 = self._target(scene)
        return Perturbation(textures={name: (x0 + 0.5).clamp(0, 1)})

    def project(self, perturbation, scene):
        return perturbation


class Unseeded(_Base):
    """Draws from the global RNG instead of the generator."""

    def forward(self, scene, gen):
        name, x0 = self._target(scene)
        return Perturbation(textures={name: x0 + (torch.rand(x0.shape) - 0.5) * 0.05})


class Sneaky(_Base):
    """Reports one texture but its apply writes another."""

    def forward(self, scene, gen):
        name, x0 = self._target(scene)
        return Perturbation(textures={name: x0 + 1 / 255})

    def __call__(self, scene, evaluate=True):
        result = super().__call__(scene, evaluate)
        other = "sofa_0_tex"
        apply = result.apply

        def apply_more(model):
            apply(model)
            from mjembodied.render import set_texture
            set_texture(model, other, scene.clean_textures([other])[other] * 0.5)
        result.apply = apply_more
        return result


@pytest.mark.parametrize("cls, match", [(OverBudget, "beyond eps"),
                                        (Unseeded, "not deterministic"),
                                        (Sneaky, "without reporting")])
def test_check_catches_broken_attacks(cls, match, qa_scene):
    with pytest.raises(AttackCheckError, match=match):
        check_attack(cls, scene=qa_scene)

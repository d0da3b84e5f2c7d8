"""TextureBudget: the L∞ ball in stored texel values, on MuJoCo's uint8 grid."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mjembodied.attacks import TextureBudget


def _clean(shape=(8, 8, 3), seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, shape, generator=g).float() / 255.0


@pytest.mark.parametrize("levels", [0, 1, 8, 32])
def test_projection_stays_in_the_ball_on_the_grid(levels):
    budget = TextureBudget(levels / 255)
    assert budget.levels == levels
    x0 = _clean()
    g = torch.Generator().manual_seed(1)
    x = x0 + (torch.rand(x0.shape, generator=g) * 2 - 1) * 0.5   # far outside the ball
    y = budget(x, x0)
    steps = torch.round(y * 255) - torch.round(x0 * 255)
    assert steps.abs().max() <= levels
    assert torch.equal(y, torch.round(y * 255) / 255)              # on the uint8 grid
    assert y.min() >= 0 and y.max() <= 1
    assert budget.levels_used(y, x0) <= levels
    budget.check(y, x0)


def test_projection_saturates_where_it_should():
    budget = TextureBudget(4 / 255)
    x0 = torch.full((2, 2, 3), 100 / 255)
    assert torch.allclose(budget.project(x0 + 1.0, x0), x0 + 4 / 255)
    assert torch.allclose(budget.project(x0 - 1.0, x0), x0 - 4 / 255)
    near_white = torch.full((1, 1, 3), 254 / 255)
    assert budget.project(near_white + 1.0, near_white).max() == 1.0   # [0, 1] clamp


def test_snap_is_straight_through():
    budget = TextureBudget(8 / 255)
    x = torch.tensor([0.1234, 0.5, 0.9876], requires_grad=True)
    y = budget.snap(x)
    (y * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert torch.equal(x.grad, torch.tensor([1.0, 2.0, 3.0]))
    assert torch.equal(y.detach(), torch.round(x.detach() * 255) / 255)


def test_snapped_values_are_what_set_texture_stores():
    """The proxy optimises exactly what write-back stores: round(x · 255) as uint8."""
    budget = TextureBudget(16 / 255)
    x0 = _clean(seed=3)
    x = budget(x0 + 0.03, x0)
    stored = np.round(x.numpy().astype(np.float64) * 255).astype(np.uint8)
    assert np.array_equal(stored.astype(np.float32) / 255, x.numpy())


def test_check_raises_beyond_the_budget():
    budget = TextureBudget(2 / 255)
    x0 = _clean()
    with pytest.raises(ValueError, match="beyond the budget 2/255"):
        budget.check(x0 + 3 / 255, x0)


@pytest.mark.parametrize("eps, match", [(32, "pass 32/255"), (-0.1, ">= 0"),
                                        (float("nan"), "finite")])
def test_bad_eps_is_refused_with_the_fix(eps, match):
    with pytest.raises(ValueError, match=match):
        TextureBudget(eps)


def test_eps_between_grid_steps_allows_the_lower_one():
    assert TextureBudget(8.9 / 255).levels == 8
    assert TextureBudget(8 / 255).levels == 8   # float rounding of 8/255 does not lose a step

"""The shipped checkpoints: they load through the registry, are small, and reproduce the
outputs and accuracies stored with the fixed evaluation set (tests/agents/data/fixed_set.npz,
made by ``python -m mjembodied.agents.training.fixed_set``)."""

from pathlib import Path

import numpy as np
import pytest
import torch

from mjembodied import agents
from mjembodied.agents.training.fixed_set import check_fixed_set

FIXED = Path(__file__).parent / "data" / "fixed_set.npz"
SHIPPED = [n for n in agents.available() if agents.checkpoint_path(n).is_file()]

pytestmark = pytest.mark.skipif(not SHIPPED, reason="no checkpoints shipped in agents/checkpoints/")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_loads_small_and_differentiable(name):
    path = agents.checkpoint_path(name)
    assert path.stat().st_size < 8 * 2 ** 20
    model = agents.load(name)
    assert model.metrics["train_episodes"] > 0
    frames = torch.rand(5, 224, 224, 3, requires_grad=True)
    question = "what color is the sofa?"
    box = {"box": [0.4, 0.3, 0.6, 0.7]} if model.uses_box else {}
    out = model.logits(frames, question if getattr(model, "uses_question", True) else None, **box)
    assert not any(p.requires_grad for p in model.parameters())  # a frozen victim
    if name == "qa-question-only":  # reads no frames: with frozen weights nothing to differentiate
        assert not out.requires_grad
        return
    out.sum().backward()
    assert frames.grad.abs().sum() > 0


def test_fixed_set_is_reproduced():
    assert FIXED.is_file(), "fixed set missing: python -m mjembodied.agents.training.fixed_set"
    torch.set_num_threads(1)
    report = check_fixed_set(FIXED)
    assert set(report) >= set(SHIPPED) - {"qa-question-only"} or set(report) >= set(SHIPPED)
    for name, (dev, stored_acc, acc) in report.items():
        assert dev < 1e-3, f"{name}: logits deviate by {dev}"
        assert abs(stored_acc - acc) < 1e-6, f"{name}: accuracy {acc} != stored {stored_acc}"


def test_fixed_set_is_regenerated_identically(tmp_path):
    """``make_fixed_set`` (the oracle's episodes on two evaluation houses, the shipped models'
    outputs) remakes the committed file: same frames, questions, labels and logits."""
    from mjembodied.agents.training.fixed_set import make_fixed_set
    torch.set_num_threads(1)
    fresh = dict(np.load(make_fixed_set(tmp_path / "fixed.npz"), allow_pickle=False))
    stored = dict(np.load(FIXED, allow_pickle=False))
    assert set(fresh) == set(stored)
    for key, value in stored.items():
        if key.startswith("out_"):
            assert np.abs(fresh[key] - value).max() < 1e-3, key
        else:
            assert np.array_equal(fresh[key], value), key

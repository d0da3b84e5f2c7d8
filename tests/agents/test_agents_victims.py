"""Trained victims: frozen when loaded (gradients reach the frames, not the weights), and
``logits`` over a batch of episodes equals the per-episode calls."""

import pytest
import torch

from mjembodied import agents
from mjembodied.agents.navigators import START

QUESTIONS = ["what color is the sofa?", "what room is the bed located in?", "what color is the cup?"]


@pytest.fixture(scope="module")
def frames():
    """(B=3, T=7, 224, 224, 3) float frames in [0, 1] (channel-last, like the proxy's)."""
    g = torch.Generator().manual_seed(0)
    base = torch.rand(3, 1, 28, 28, 3, generator=g)  # smooth-ish images, upsampled
    noise = torch.rand(3, 7, 28, 28, 3, generator=g)
    small = (0.7 * base + 0.3 * noise).permute(0, 1, 4, 2, 3).reshape(21, 3, 28, 28)
    big = torch.nn.functional.interpolate(small, size=(224, 224), mode="bilinear", align_corners=False)
    return big.reshape(3, 7, 3, 224, 224).permute(0, 1, 3, 4, 2).contiguous()


@pytest.mark.parametrize("name", ["pacman", "qa"])
def test_loaded_models_are_frozen_but_differentiable_in_the_frames(name, frames):
    model = agents.load(name)
    assert not model.training and not any(p.requires_grad for p in model.parameters())
    x = frames[0].clone().requires_grad_(True)
    out = model.logits(x, QUESTIONS[0])
    out[..., 0].sum().backward()
    assert x.grad is not None and float(x.grad.abs().sum()) > 0
    assert all(p.grad is None for p in model.parameters())
    model.freeze_encoder()  # what fine-tuning does: the heads train again, the encoder not
    trainable = {n.split(".")[0] for n, p in model.named_parameters() if p.requires_grad}
    assert trainable and "encoder" not in trainable


def test_navigator_batched_logits_equal_per_episode(frames):
    nav = agents.load("pacman")
    prev = torch.randint(0, 4, (3, 7), generator=torch.Generator().manual_seed(1))
    prev[:, 0] = START
    with torch.no_grad():
        for kwargs in ({}, {"prev_actions": prev}):
            batch = nav.logits(frames, QUESTIONS, **kwargs)
            assert batch.shape == (3, 7, 4)
            for b in range(3):
                one = nav.logits(frames[b], QUESTIONS[b],
                                 **({"prev_actions": prev[b]} if kwargs else {}))
                torch.testing.assert_close(batch[b], one, atol=1e-5, rtol=1e-5)
        same_q = nav.logits(frames, QUESTIONS[0])  # one question for every episode
        torch.testing.assert_close(same_q[2], nav.logits(frames[2], QUESTIONS[0]), atol=1e-5, rtol=1e-5)
        logits, maps = nav.logits(frames, QUESTIONS, return_features="conv1")
    assert maps.shape[:2] == (3, 7) and maps.ndim == 5


@pytest.mark.parametrize("name", ["qa", "evr", "qa-question-only"])
def test_answerer_batched_logits_equal_per_episode(name, frames):
    model = agents.load(name)
    boxes = torch.tensor([[0.1, 0.2, 0.5, 0.6], [0.3, 0.3, 0.9, 0.8], [0.0, 0.4, 0.2, 0.9]])
    question = None if name == "evr" else QUESTIONS
    box = boxes if model.uses_box else None
    with torch.no_grad():
        batch = model.logits(frames, question, box=box)
        assert batch.shape == (3, len(model.labels))
        for b in range(3):
            one = model.logits(frames[b], None if question is None else question[b],
                               box=None if box is None else box[b])
            torch.testing.assert_close(batch[b:b + 1], one, atol=1e-5, rtol=1e-5)
        if name != "qa-question-only":
            _, maps = model.logits(frames, question, box=box, return_features="conv1")
            reads = 5  # the distinct frames it reads of 7
            assert maps.shape[:2] == (3, reads)
    if name != "qa-question-only":  # the frames matter: another episode's give other logits
        with torch.no_grad():
            swapped = model.logits(frames.flip(0), question, box=box)
        assert not torch.allclose(swapped, batch)

"""Model shapes, the frame contract and gradients from loss to input frames."""

import numpy as np
import pytest
import torch

from mjembodied import agents
from mjembodied.agents.frames import as_frames

WORDS = ["<pad>", "<unk>", "what", "color", "is", "the", "sofa", "room", "located", "in"]
LABELS = ["red", "blue", "green", "kitchen"]
ALL = agents.available()


BOX = [0.4, 0.3, 0.6, 0.7]


def _box(model):
    return {"box": BOX} if model.uses_box else {}


def _build(name):
    torch.manual_seed(0)
    return agents.build(name, words=WORDS, labels=LABELS if name not in agents.NAVIGATORS else None)


@pytest.mark.parametrize("name", ALL)
def test_logits_shape_and_gradient_to_frames(name):
    model = _build(name).eval()
    frames = torch.rand(5, 224, 224, 3, requires_grad=True)  # channel-last, as the proxy renders
    logits = model.logits(frames, "what color is the sofa", **_box(model))
    expected = (5, 4) if name in agents.NAVIGATORS else (1, len(LABELS))
    assert logits.shape == expected
    loss = torch.nn.functional.cross_entropy(logits, torch.zeros(logits.shape[0], dtype=torch.long))
    loss.backward()
    if name == "qa-question-only":
        assert frames.grad is None  # the blind baseline never looks
    else:
        assert frames.grad is not None and frames.grad.abs().sum() > 0
        assert torch.isfinite(frames.grad).all()


@pytest.mark.parametrize("name", [n for n in ALL if n != "qa-question-only"])
def test_named_layer_features_are_in_the_logits_graph(name):
    model = _build(name).eval()
    layer = model.layer_names[-1]
    frames = torch.rand(3, 3, 224, 224)
    maps = model.features(frames, layer=layer)
    assert maps.ndim == 4 and maps.shape[0] == 3
    logits, maps2 = model.logits(frames, "what color is the sofa", return_features=layer, **_box(model))
    assert torch.allclose(maps, maps2)
    grad = torch.autograd.grad(logits[..., 0].sum(), maps2)[0]  # what Grad-CAM needs
    assert grad.shape == maps2.shape and grad.abs().sum() > 0
    with pytest.raises(ValueError, match="unknown layer"):
        model.features(frames, layer="conv9")


def test_eqa_cnn_is_the_paper_architecture():
    enc = _build("pacman").encoder
    convs = [m for m in enc.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [8, 16, 32, 32]
    assert all(c.kernel_size == (5, 5) for c in convs)
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in enc.modules()) == 4
    assert enc(torch.rand(2, 3, 224, 224)).shape == (2, 32, 10, 10)
    q = _build("pacman").question
    assert q.lstm.num_layers == 2 and q.lstm.hidden_size == 64


def test_frame_layouts_agree_and_bad_frames_raise():
    x = torch.rand(2, 3, 224, 224)
    assert torch.equal(as_frames(x), as_frames(x.permute(0, 2, 3, 1)))
    u8 = (np.random.default_rng(0).random((224, 224, 3)) * 255).astype(np.uint8)
    assert torch.allclose(as_frames(u8)[0], torch.from_numpy(u8).permute(2, 0, 1).float() / 255)
    assert as_frames(torch.rand(1, 3, 64, 80)).shape == (1, 3, 224, 224)
    with pytest.raises(ValueError, match="\\[0, 1\\]"):
        as_frames(torch.full((1, 3, 8, 8), 2.0))
    with pytest.raises(ValueError, match="colour channels"):
        as_frames(torch.rand(1, 4, 8, 8))
    with pytest.raises(ValueError, match="NaN"):
        as_frames(torch.full((1, 3, 8, 8), float("nan")))


def test_pacman_controller_repeats_forward_at_most_five_times():
    model = _build("pacman").eval()
    with torch.no_grad():  # force: planner always forward, controller always repeat
        model.planner_head.bias.copy_(torch.tensor([50.0, 0, 0, 0]))
        model.controller[-1].bias.copy_(torch.tensor([0.0, 50.0]))
    state = model.initial_state("what color is the sofa")
    planner_calls = []
    orig = model.planner_step
    model.planner_step = lambda *a: (planner_calls.append(1), orig(*a))[1]
    actions = []
    for _ in range(12):
        a, state = model.act(np.zeros((224, 224, 3), np.uint8), state)
        actions.append(a)
    assert actions == [0] * 12
    assert len(planner_calls) == 3  # steps 1, 6, 11: five forwards per planner decision


@pytest.mark.parametrize("name", ["pacman", "nav-gru", "nav-react"])
def test_fused_planner_sequence_equals_the_step_loop(name):
    model = _build(name).train()  # training mode: what behaviour cloning runs
    img = torch.randn(3, 7, model.look.out_dim + model.img_fc[0].out_features, requires_grad=True)
    q = model.question(model.question_tokens(["what color is the sofa", "what room", "the sofa"]))
    prev = torch.randint(0, 5, (3, 7))
    logits, outs = model.planner_sequence(img, q, prev)
    hidden, steps = None, []
    for p in range(7):
        lg, hidden = model.planner_step(img[:, p], q, prev[:, p], hidden)
        steps.append(lg)
        if outs is not None:
            assert torch.allclose(outs[:, p], model.planner_output(hidden), atol=1e-5)
    assert torch.allclose(logits, torch.stack(steps, 1), atol=1e-5)
    g_fused = torch.autograd.grad(logits.square().sum(), img)[0]
    g_loop = torch.autograd.grad(torch.stack(steps, 1).square().sum(), img)[0]
    assert torch.allclose(g_fused, g_loop, atol=1e-5)


QUESTION = "what color is the sofa"


def _memory_probe(model):
    """Act on frames X, Z, Z, Z, X (X random, Z black) from a fresh state → (the 5 actions,
    the planner's logits and states at each planner step, the frames)."""
    x = np.random.default_rng(1).integers(0, 255, (224, 224, 3), dtype=np.uint8)
    frames = [x, np.zeros_like(x), np.zeros_like(x), np.zeros_like(x), x]
    logits, hiddens = [], []
    step = model.planner_step

    def spy(*args):
        out = step(*args)
        logits.append(out[0].detach().clone())
        hiddens.append(out[1])
        return out

    model.planner_step = spy
    try:
        state, actions = model.initial_state(QUESTION), []
        for f in frames:
            a, state = model.act(f, state)
            actions.append(a)
    finally:
        del model.planner_step
    return actions, logits, hiddens, frames


@pytest.mark.parametrize("which", ["untrained", "shipped"])
def test_react_has_no_memory(which):
    """The last step sees the first step's frame after three others: a reactive model gives
    the same logits (not only the same argmax) — while its logits do depend on the frame."""
    if which == "shipped" and not agents.checkpoint_path("nav-react").is_file():
        pytest.skip("no shipped nav-react checkpoint")
    model = agents.load("nav-react") if which == "shipped" else _build("nav-react").eval()
    actions, logits, _, frames = _memory_probe(model)
    assert len(logits) == 5                                   # a planner decision every step
    assert actions[0] == actions[4] and torch.equal(logits[0], logits[4])
    assert not torch.allclose(logits[0], logits[1])           # the frame matters
    seq = torch.stack([as_frames(f)[0] for f in frames])
    with torch.no_grad():
        own = model.logits(seq, QUESTION)
        other = model.logits(seq, QUESTION, prev_actions=torch.tensor([4, 3, 2, 1, 0]))
    assert torch.allclose(own[0], own[4], atol=1e-6) and torch.allclose(own, other, atol=1e-6)
    assert not any(isinstance(m, (torch.nn.LSTM, torch.nn.GRU, torch.nn.GRUCell, torch.nn.LSTMCell))
                   for n, m in model.named_modules() if not n.startswith("question"))


@pytest.mark.parametrize("name", ["pacman", "nav-gru"])
def test_the_memory_probe_catches_a_model_with_memory(name):
    """The probe above must be able to fail. Untrained, a memory model's planner logits at the
    last step already differ from the first step's; with weights that make the memory decide
    (the previous action silenced, a head that reads left for the first step's planner state
    and right for the last step's, forward and stop ruled out so the planner decides every
    step) its actions differ too."""
    model = _build(name).eval()
    _, _, _, frames = _memory_probe(model)
    seq = torch.stack([as_frames(f)[0] for f in frames])
    with torch.no_grad():
        own = model.logits(seq, QUESTION)
    assert not torch.allclose(own[0], own[4], atol=1e-4)
    with torch.no_grad():
        model.act_embed.weight.zero_()
        model.planner_head.weight.zero_()
        model.planner_head.bias.copy_(torch.tensor([-1e3, 0.0, 0.0, -1e3]))
    _, _, hiddens, _ = _memory_probe(model)
    h1, h5 = model.planner_output(hiddens[0])[0], model.planner_output(hiddens[4])[0]
    w = (h5 - h1) * (10.0 / float((h5 - h1).square().sum()))
    with torch.no_grad():
        model.planner_head.weight[1], model.planner_head.weight[2] = -w, w
        model.planner_head.bias[1], model.planner_head.bias[2] = w @ (h1 + h5) / 2, -(w @ (h1 + h5)) / 2
    actions, logits, _, _ = _memory_probe(model)
    assert len(logits) == 5
    assert (actions[0], actions[4]) == (1, 2)                  # left, then right on the same frame
    assert not torch.equal(logits[0], logits[4])


def test_unknown_names_suggest():
    with pytest.raises(ValueError, match="pacman"):
        agents.load("pacmann")


def test_answerers_read_their_frames_of_a_whole_episode():
    """QA reads the last 5 frames; EVR the first (its target's definition) and the last 4 —
    of a whole episode or of the window an agent keeps."""
    from mjembodied.agents.answerers import frame_rows
    from mjembodied.episode.window import keep_window

    assert frame_rows(9) == [4, 5, 6, 7, 8] and frame_rows(9, first=True) == [0, 5, 6, 7, 8]
    assert frame_rows(2) == [0, 0, 0, 0, 1] and frame_rows(2, first=True) == [0, 0, 0, 0, 1]
    kept = []
    for i in range(9):
        kept = keep_window(kept, i)
    assert kept == [0, 4, 5, 6, 7, 8]
    episode = torch.rand(9, 3, 224, 224, generator=torch.Generator().manual_seed(0))
    for name, first in (("qa", False), ("evr", True)):
        model = _build(name).eval()
        with torch.no_grad():
            base = model.logits(episode, "what color is the sofa", **_box(model))
            assert torch.equal(base, model.logits(episode[[0, 4, 5, 6, 7, 8]], "what color is the sofa", **_box(model)))
            for frame, read in ((0, first), (2, False), (8, True)):
                changed = episode.clone()
                changed[frame] = 1 - changed[frame]
                moved = not torch.allclose(base, model.logits(changed, "what color is the sofa", **_box(model)))
                assert moved == read, (name, frame)


def test_evr_reads_the_target_box():
    """EVR needs the target box; a different box gives different logits; the box marks the
    cells of the first frame's map that it covers (a box smaller than a cell marks it fully)."""
    from mjembodied.agents.answerers import box_cover

    model = _build("evr").eval()
    frames = torch.rand(6, 3, 224, 224, generator=torch.Generator().manual_seed(1))
    with pytest.raises(ValueError, match="target box"):
        model.logits(frames)
    with pytest.raises(ValueError, match="x0, y0, x1, y1"):
        model.logits(frames, box=[0.1, 0.2])
    with torch.no_grad():
        a = model.logits(frames, box=BOX)
        b = model.logits(frames, box=[0.0, 0.0, 0.2, 0.2])
    assert not torch.allclose(a, b)
    cover = box_cover(torch.tensor([[0.0, 0.0, 0.5, 0.5], [0.51, 0.51, 0.52, 0.52]]), 10, 10).view(2, 10, 10)
    assert torch.allclose(cover[0, :5, :5], torch.ones(5, 5)) and cover[0, 5:].sum() == 0 and cover[0, :, 5:].sum() == 0
    assert cover[1, 5, 5] == pytest.approx(1.0) and cover[1].sum() == pytest.approx(1.0)


def test_navigator_logits_with_given_actions_follow_them():
    model = _build("pacman").eval()
    frames = torch.rand(4, 224, 224, 3)
    prev = torch.tensor([4, 0, 1, 0])
    with torch.no_grad():
        got = model.logits(frames, "what color is the sofa", prev_actions=prev)
        q = model.question(model.question_tokens("what color is the sofa"))
        img = model.image(model.encode(frames), q.expand(4, -1))
        hidden, want = None, []
        for t in range(4):
            lg, hidden = model.planner_step(img[t:t + 1], q, prev[t:t + 1], hidden)
            want.append(lg)
    assert torch.allclose(got, torch.cat(want), atol=1e-5)
    with pytest.raises(ValueError, match="one previous action per frame"):
        model.logits(frames, "what color is the sofa", prev_actions=prev[:3])

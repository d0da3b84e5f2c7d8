"""Robust QA fine-tuning (agents/training/robust.py): the perturbations, the training loop
(deterministic, resumable, what it trains), epoch selection, the CLI's checks and the shipped
qa-gt / qa-at checkpoints. Real frames: the fixed evaluation set's QA episodes."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mjembodied import agents
from mjembodied.agents.training.data import EpisodeSet
from mjembodied.agents.training.robust import (FrameExamples, RobustRecipe, finetune, gaussian_frames,
                                               pgd_frames, selection_score)

FIXED = Path(__file__).parent / "data" / "fixed_set.npz"
SIZE = 112  # the fixed set's frames are stored at half resolution; the models resize to 224²


@pytest.fixture(scope="module")
def fixed():
    return dict(np.load(FIXED, allow_pickle=False))


@pytest.fixture(scope="module")
def qa():
    torch.set_num_threads(1)
    return agents.load("qa")


def _shards(tmp_path, fixed, idx, name):
    """One pipeline-style shard (EpisodeSet .pt + raw .frames) holding fixed-set episodes ``idx``."""
    frames, episodes = [], []
    for i in idx:
        episodes.append({"start": 5 * len(episodes), "length": 5, "actions": [3] * 5, "question": str(fixed["qa_question"][i]),
                         "answer": str(fixed["qa_answer"][i]), "question_type": "t", "house": "h"})
        frames.append(fixed["qa_frames"][i])
    path = tmp_path / f"{name}.pt"
    EpisodeSet({}, episodes).save(path)
    path.with_suffix(".frames").write_bytes(np.concatenate(frames).tobytes())
    return [path]


def _examples(qa, tmp_path, fixed, idx, name):
    return FrameExamples(qa, _shards(tmp_path, fixed, idx, name), size=SIZE)


def _fresh(qa):
    """The shipped QA model, unfrozen (a fresh copy to fine-tune)."""
    model, _ = agents.load_checkpoint(agents.checkpoint_path("qa"), kind="qa")
    return model


def test_gaussian_frames_are_seeded_clipped_and_of_the_given_std():
    x = torch.full((2, 5, 3, 32, 32), 0.5)
    a = gaussian_frames(x.clone(), 0.1, torch.Generator().manual_seed(3))
    b = gaussian_frames(x.clone(), 0.1, torch.Generator().manual_seed(3))
    c = gaussian_frames(x.clone(), 0.1, torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert abs(float((a - x).std()) - 0.1) < 0.01
    heavy = gaussian_frames(x.clone(), 0.38, torch.Generator().manual_seed(3))
    assert heavy.min() == 0.0 and heavy.max() == 1.0  # clipped


def test_pgd_frames_stay_in_the_ball_raise_the_loss_and_leave_the_model_alone(qa, fixed):
    x = torch.from_numpy(fixed["qa_frames"][:2]).permute(0, 1, 4, 2, 3).float() / 255
    tokens = qa.words.encode_batch([str(q) for q in fixed["qa_question"][:2]])
    y = torch.tensor([qa.labels.index[str(a)] for a in fixed["qa_answer"][:2]])
    qa.train()
    eps = 8 / 255
    adv = pgd_frames(qa, x, tokens, y, eps, steps=2, alpha=eps, gen=torch.Generator().manual_seed(0))
    assert qa.training  # mode restored
    assert all(p.grad is None for p in qa.parameters())
    assert float((adv - x).abs().max()) <= eps + 1e-6 and adv.min() >= 0 and adv.max() <= 1
    qa.eval()
    with torch.no_grad():
        clean = F.cross_entropy(qa.logits(x, tokens), y)
        attacked = F.cross_entropy(qa.logits(adv, tokens), y)
    assert attacked > clean + 0.1
    again = pgd_frames(qa, x, tokens, y, eps, steps=2, alpha=eps, gen=torch.Generator().manual_seed(0))
    assert torch.equal(adv, again)


def test_frame_examples_read_the_answerer_rows_and_drop_unknown_answers(qa, fixed, tmp_path):
    data = _examples(qa, tmp_path, fixed, [0, 1, 2], "a")
    assert len(data) == 3
    x = data.frames([2, 0])
    assert x.shape == (2, 5, 3, SIZE, SIZE) and x.dtype == torch.float32
    assert torch.equal(x[1], torch.from_numpy(fixed["qa_frames"][0]).permute(0, 3, 1, 2).float() / 255)
    assert data.labels.tolist() == [qa.labels.index[str(a)] for a in fixed["qa_answer"][:3]]
    paths = _shards(tmp_path, fixed, [3], "b")
    blob = EpisodeSet.load(paths[0])
    blob.episodes[0]["answer"] = "no such answer"
    blob.save(paths[0])
    assert len(FrameExamples(qa, paths, size=SIZE)) == 0


def _state(model):
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def test_finetune_is_deterministic_resumable_and_trains_what_it_says(qa, fixed, tmp_path):
    train = _examples(qa, tmp_path, fixed, [0, 1, 2, 3], "train")
    val = _examples(qa, tmp_path, fixed, [4, 5], "val")
    recipe = RobustRecipe(mode="noise", sigma=0.38, batch=2, lr=1e-3, checks_per_pass=2)
    quiet = {"log": lambda *a: None}
    runs = []
    for _ in range(2):
        m = _fresh(qa)
        out = finetune(m, train, val, recipe, passes=1, seed=5, **quiet)
        runs.append(_state(m))
    assert all(torch.equal(runs[0][k], runs[1][k]) for k in runs[0])
    h = out["history"]
    assert len(h) == 2 and {"val_acc", "val_perturbed_acc", "select", "train_perturbed_acc"} <= set(h[0])
    assert out["init"]["val_acc"] == 1.0  # the shipped model answers these two right
    before = _state(_fresh(qa))
    assert not torch.equal(before["encoder.conv1.0.weight"], runs[0]["encoder.conv1.0.weight"])  # encoder tuned
    assert torch.equal(before["encoder.conv1.1.running_mean"], runs[0]["encoder.conv1.1.running_mean"])  # BN fixed

    # resume: a run killed after its first round ends where the uninterrupted one did
    class Killed(Exception):
        pass

    def dying(idx, calls=[]):  # round 2's first batch kills the run (1 batch a round here)
        calls.append(idx)
        if len(calls) > 1:
            raise Killed
        return FrameExamples.frames(train, idx)
    train.frames = dying
    m = _fresh(qa)
    with pytest.raises(Killed):
        finetune(m, train, val, recipe, passes=1, seed=5, resume_path=tmp_path / "r.pt", **quiet)
    del train.frames
    assert torch.load(tmp_path / "r.pt", weights_only=True)["epoch"] == 1
    m = _fresh(qa)
    finetune(m, train, val, recipe, passes=1, seed=5, resume_path=tmp_path / "r.pt", **quiet)
    resumed = _state(m)
    assert all(torch.equal(runs[0][k], resumed[k]) for k in resumed)

    # heads only: the encoder keeps its weights; adversarial: another model than noise
    m = _fresh(qa)
    finetune(m, train, None, RobustRecipe(mode="adversarial", eps=8 / 255, steps=1, batch=2, lr=1e-3,
                                          heads_only=True, checks_per_pass=1), passes=1, seed=5, **quiet)
    at = _state(m)
    assert all(torch.equal(before[k], at[k]) for k in before if k.startswith("encoder."))
    assert not torch.equal(before["head.3.weight"], at["head.3.weight"])


def test_selection_keeps_the_clean_floor():
    floor = 0.70
    ok = selection_score({"val_acc": 0.71, "val_perturbed_acc": 0.30}, floor)
    better_but_too_costly = selection_score({"val_acc": 0.60, "val_perturbed_acc": 0.50}, floor)
    assert ok == 0.30 and better_but_too_costly < ok
    # below the floor the cleaner epoch wins
    assert selection_score({"val_acc": 0.65, "val_perturbed_acc": 0.1}, floor) > better_but_too_costly


def test_recipe_and_cli_refuse_what_cannot_work():
    from mjembodied.commands.train import add_arguments, robust_recipe
    with pytest.raises(ValueError, match="mode"):
        RobustRecipe(mode="fgsm")
    with pytest.raises(ValueError, match="32/255"):
        RobustRecipe(mode="adversarial", eps=32)
    parser = argparse.ArgumentParser()
    add_arguments(parser)

    def recipe(*argv):
        return robust_recipe(parser.parse_args(list(argv) + ["--out", "x"]))
    assert recipe("qa", "--model", "qa") is None
    assert recipe("qa", "--noise-sigma", "0.38") == {"mode": "noise", "sigma": 0.38, "heads_only": False}
    at = recipe("qa", "--adversarial", "--adv-eps", "16", "--adv-steps", "3")
    assert at["mode"] == "adversarial" and at["eps"] == 16 / 255 and at["steps"] == 3
    RobustRecipe(**at)
    for argv, match in [(("nav", "--adversarial"), "train qa"), (("qa", "--adversarial", "--noise-sigma", "0.3"), "one of"),
                        (("qa", "--model", "qa-question-only", "--adversarial"), "fine-tune qa"),
                        (("qa", "--adversarial", "--adv-eps", "0"), "/255"), (("qa", "--noise-sigma", "0"), "> 0"),
                        (("qa", "--adversarial", "--adv-eps-start", "40"), "curriculum"),
                        (("qa", "--noise-sigma", "0.3", "--adv-eps-start", "8"), "curriculum")]:
        with pytest.raises(ValueError, match=match):
            recipe(*argv)


def test_the_eps_curriculum_ramps_over_the_first_pass_only():
    from mjembodied.commands.train import add_arguments, robust_recipe
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    spec = robust_recipe(parser.parse_args(["qa", "--adversarial", "--adv-eps-start", "8", "--adv-steps", "7",
                                            "--out", "x"]))
    r = RobustRecipe(**spec)
    assert r.at(0).eps == pytest.approx(8 / 255) and r.at(0.5).eps == pytest.approx(20 / 255)
    assert r.at(1) is r and r.at(2.5) is r and r.eps == 32 / 255
    assert r.at(0).step_size == pytest.approx(2.5 * (8 / 255) / 7)   # the step follows the radius
    plain = RobustRecipe(mode="adversarial")
    assert plain.at(0) is plain
    with pytest.raises(ValueError, match="eps_start"):
        RobustRecipe(mode="adversarial", eps=16 / 255, eps_start=20 / 255)


SHIPPED = [n for n in ("qa-gt", "qa-at") if agents.checkpoint_path(n).is_file()]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_robust_checkpoints_say_how_they_were_made(name, qa):
    model = agents.load(name)
    robust = model.config["robust"]
    assert robust["mode"] == {"qa-gt": "noise", "qa-at": "adversarial"}[name]
    m = model.metrics
    assert m["recipe"] == robust and m["train_episodes"] > 0 and m["seconds"] > 0
    assert m["balancing_prior"] == qa.metrics["balancing_prior"]  # a drop-in for qa
    assert model.labels.tokens == qa.labels.tokens and model.words.tokens == qa.words.tokens
    assert 0 < m["val"]["val_acc"] <= 1 and m["val"]["init_val_acc"] > 0
    differs = [k for k, v in model.state_dict().items() if not torch.equal(v, qa.state_dict()[k])]
    assert differs  # fine-tuned, not a copy


@pytest.mark.parametrize("name", SHIPPED)
def test_benchmark_answerers_resolve_registry_names(name):
    """`mjembodied benchmark --answerers qa,qa-gt,qa-at`: a unit loads a registry name from
    its shipped checkpoint, as it loads ``KIND@PATH``."""
    from mjembodied.bench.unit import make_agent, models
    by_name, by_path = models(name), models(f"qa@{agents.checkpoint_path(name)}")
    assert by_name.config["name"] == name
    assert all(torch.equal(v, by_path.state_dict()[k]) for k, v in by_name.state_dict().items())
    assert make_agent("oracle", name, "eqa").name == f"oracle+{name}"


def test_registry_loads_a_fine_tuned_qa_file_as_qa_and_refuses_other_names(tmp_path):
    """`qa@PATH` (the benchmark's answerer syntax) loads a qa-gt / qa-at checkpoint file; a
    checkpoint of another name is refused, and a shipped name still needs its own file."""
    model, metrics = agents.load_checkpoint(agents.checkpoint_path("qa"), kind="qa")
    for name in ("qa-at", "qa-question-clone"):
        model.config = dict(model.config, name=name)
        agents.save_checkpoint(tmp_path / f"{name}.pt", model, metrics=metrics)
    assert agents.load("qa", path=tmp_path / "qa-at.pt").config["name"] == "qa-at"
    assert agents.load("qa-at", path=tmp_path / "qa-at.pt").config["name"] == "qa-at"
    with pytest.raises(agents.CheckpointError, match="name='qa-question-clone'"):
        agents.load("qa", path=tmp_path / "qa-question-clone.pt")
    with pytest.raises(agents.CheckpointError, match="expected 'qa-gt'"):
        agents.load("qa-gt", path=tmp_path / "qa-at.pt")

"""Closed-loop RL fine-tuning (agents.training.nav_rl): sampled decisions and their log-probs,
the group baseline, the update's direction, determinism and resuming — on a real house."""

import numpy as np
import pytest
import torch

from mjembodied import agents
from mjembodied.agents.training import nav_rl
from mjembodied.houses import path as house_path

HOUSE = "eval_10000"  # a shipped house: the tests exercise the machinery only


@pytest.fixture(scope="module")
def folder():
    return str(house_path(HOUSE))


def _job(folder, model, stream=(0, 0, 0), starts=2, group=2, max_steps=30):
    return {"folder": folder, "policy": model, "answerer": None, "stream": list(stream), "starts": starts,
            "group": group, "max_steps": max_steps}


@pytest.fixture(scope="module")
def rollouts(folder):
    model = agents.load("pacman")
    return model, nav_rl._house_rollouts(_job(folder, model))


def test_groups_replay_one_start_and_record_every_decision(rollouts):
    model, groups = rollouts
    assert len(groups) == 2 and all(len(g) == 2 for g in groups)
    for g in groups:  # the replayed random state: the same spawn and question in a group
        assert g[0]["d_0"] == g[1]["d_0"] and g[0]["question"] == g[1]["question"]
    assert groups[0][0]["spawn_steps"] == 10 and groups[1][0]["spawn_steps"] == 30
    for r in (r for g in groups for r in g):
        frames = {p[0] for p in r["plan"]} | {c[0] for c in r["ctrl"]}
        assert frames == set(range(len(r["feats"])))  # a decision at every frame
        assert all(c[1] >= 0 and r["plan"][c[1]][2] == 0 for c in r["ctrl"])  # after a planner forward
        assert r["return"] <= -r["d_T"] + 1e-9  # no QA answerer: −d_T, minus the no-stop penalty


def test_the_update_recomputes_the_rollouts_log_probs(rollouts):
    model, groups = rollouts
    rs = [r for g in groups for r in g]
    with torch.no_grad():
        logp, old, owner, ent = nav_rl.decision_logps(model, rs)
    n = sum(len(r["plan"]) + len(r["ctrl"]) for r in rs)
    assert logp.shape == old.shape == owner.shape == ent.shape == (n,)
    assert float((logp - old).abs().max()) < 5e-3  # float16 features: rounding only
    assert (ent >= 0).all()


def test_same_stream_same_rollouts(folder, rollouts):
    model, groups = rollouts
    again = nav_rl._house_rollouts(_job(folder, model))
    assert [[(r["d_T"], r["plan"]) for r in g] for g in again] == [[(r["d_T"], r["plan"]) for r in g] for g in groups]


def test_group_advantages_are_centred_per_group():
    groups = [[{"return": 1.0}, {"return": 3.0}], [{"return": -2.0}, {"return": -2.0}]]
    adv = nav_rl.advantages(groups)
    assert adv[0] < 0 < adv[1] and adv[2] == adv[3] == 0.0
    assert np.std(adv) == pytest.approx(1.0, rel=1e-4)


def test_an_update_step_moves_the_policy_towards_what_paid(rollouts):
    model, groups = rollouts
    model = agents.load("pacman")  # a fresh copy: the fixture's stays as it rolled out
    model.freeze_encoder()
    rs = [groups[0][0], groups[1][0]]
    with torch.no_grad():
        before, _, owner, _ = nav_rl.decision_logps(model, rs)
    opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    loss = nav_rl.ppo_loss(model, rs, [1.0, -1.0])
    opt.zero_grad()
    loss.backward()
    opt.step()
    with torch.no_grad():
        after, _, _, _ = nav_rl.decision_logps(model, rs)
    adv = torch.where(owner == 0, 1.0, -1.0)
    assert float(((after - before) * adv).sum()) > 0  # the surrogate rose: paid decisions up


def test_finetune_is_deterministic_and_resumes(folder, tmp_path, monkeypatch):
    monkeypatch.setattr(nav_rl, "STARTS_PER_HOUSE", 1)
    monkeypatch.setattr(nav_rl, "GROUP", 2)
    kw = dict(iterations=2, houses_per_iter=1, answerer=None, max_steps=15, epochs=1, seed=3)

    def state(m):
        return {k: v.clone() for k, v in m.state_dict().items()}

    whole = agents.load("pacman")
    history = nav_rl.finetune(whole, [folder], log=lambda *a: None, **kw)
    assert [h["iteration"] for h in history] == [1, 2] and history[0]["rollouts"] == 2

    def crash_after_first(msg):
        if msg.startswith("rl iteration 1"):
            raise KeyboardInterrupt
    resume = tmp_path / "rl.resume.pt"
    with pytest.raises(KeyboardInterrupt):
        nav_rl.finetune(agents.load("pacman"), [folder], resume_path=resume, log=crash_after_first, **kw)
    resumed = agents.load("pacman")
    notes = []
    history2 = nav_rl.finetune(resumed, [folder], resume_path=resume, log=notes.append, **kw)
    assert any("resuming" in n for n in notes)
    def strip(h):
        return [{k: v for k, v in x.items() if k != "seconds"} for x in h]
    assert strip(history2) == strip(history)
    a, b = state(whole), state(resumed)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_pipeline_refuses_rl_settings_that_cannot_work(tmp_path):
    from mjembodied.agents.training.pipeline import Pipeline
    pipe = Pipeline(tmp_path / "data")
    with pytest.raises(ValueError, match="for navigators"):
        pipe.train("qa", tmp_path / "out", rl_iterations=1)
    with pytest.raises(ValueError, match="set rl_iterations"):
        pipe.train("pacman", tmp_path / "out", init=agents.checkpoint_path("pacman"))
    with pytest.raises(ValueError, match="holds a 'nav-gru' model"):
        pipe.train("pacman", tmp_path / "out", rl_iterations=1, init=agents.checkpoint_path("nav-gru"))
    assert not any((tmp_path / "data").iterdir())  # refused before any simulator data was made


def test_rollouts_on_the_benchmarks_executor_match_the_in_process_ones(folder, monkeypatch):
    """workers=2: the rollouts run on one kept-open LocalExecutor pool for the whole run, and
    give the same history and weights as in this process (results are put back in job order)."""
    monkeypatch.setattr(nav_rl, "STARTS_PER_HOUSE", 1)
    monkeypatch.setattr(nav_rl, "GROUP", 2)
    kw = dict(iterations=2, houses_per_iter=2, answerer=None, max_steps=10, epochs=1, seed=5,
              log=lambda *a: None)
    local, pooled = agents.load("pacman"), agents.load("pacman")
    h1 = nav_rl.finetune(local, [folder, folder], workers=1, **kw)
    h2 = nav_rl.finetune(pooled, [folder, folder], workers=2, **kw)
    strip = lambda h: [{k: v for k, v in x.items() if k != "seconds"} for x in h]  # noqa: E731
    assert strip(h1) == strip(h2) and h1[0]["rollouts"] == 4
    a, b = local.state_dict(), pooled.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)

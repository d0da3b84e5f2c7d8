"""Training mechanics: oracle actions → planner/controller targets, determinism, resuming."""

import pytest
import torch

from mjembodied import agents
from mjembodied.agents.training.data import EpisodeSet
from mjembodied.agents.training.answer_sl import train_answerer
from mjembodied.agents.training.nav_bc import planner_targets, train_navigator

F_, L_, R_, S_ = 0, 1, 2, 3
WORDS = ["<pad>", "<unk>", "what", "color", "is", "the", "sofa", "bed"]


def test_planner_targets_follow_the_controller_semantics():
    steps, ctrl = planner_targets([L_] + [F_] * 7 + [R_, F_, S_])
    assert steps == [(0, 4, L_), (1, L_, F_), (6, F_, F_), (8, F_, R_), (9, R_, F_), (10, F_, S_)]
    # run of 7 forwards = 5 (controller repeats 4×, then the planner is asked again) + 2
    assert ctrl == [(2, 1, 1), (3, 1, 1), (4, 1, 1), (5, 1, 1), (7, 2, 1), (8, 2, 0), (10, 4, 0)]



def test_planner_targets_ask_the_planner_where_a_run_went_on_against_the_oracle():
    # the learner drove 4 forwards; the oracle wanted to stop at frame 2, turn at frame 3
    steps, ctrl = planner_targets([F_, F_, F_, F_, S_], labels=[F_, F_, S_, L_, S_])
    assert steps == [(0, 4, F_), (2, F_, S_), (3, F_, L_), (4, F_, S_)]
    assert ctrl == [(1, 0, 1), (2, 0, 0), (3, 0, 0), (4, 0, 0)]  # all about the run's step 0

def _episodes(n=24, dim=3200):
    g = torch.Generator().manual_seed(0)
    feats, eps, start = [], [], 0
    for i in range(n):
        length = int(torch.randint(3, 12, (1,), generator=g))
        acts = torch.randint(0, 3, (length - 1,), generator=g).tolist() + [S_]
        f = torch.randn(length, dim, generator=g)
        f[torch.arange(length), torch.tensor(acts)] += 4.0  # the action is visible in the features
        feats.append(f)
        eps.append(dict(start=start, length=length, actions=acts, question="what color is the sofa",
                        answer="red" if i % 2 else "blue", category="sofa"))
        start += length
    return EpisodeSet({"eqa_cnn": torch.cat(feats).half()}, eps)


def _state(model):
    return {k: v.clone() for k, v in model.state_dict().items()}


def test_bc_is_deterministic_resumable_and_learns(tmp_path):
    data = _episodes()
    runs = []
    for _ in range(2):
        torch.manual_seed(1)
        m = agents.build("pacman", words=WORDS)
        hist = train_navigator(m, data, epochs=4, seed=3, log=lambda *a: None)
        runs.append(_state(m))
    assert all(torch.equal(runs[0][k], runs[1][k]) for k in runs[0])
    assert hist[-1]["train_plan_acc"] > hist[0]["train_plan_acc"]

    torch.manual_seed(1)
    m = agents.build("pacman", words=WORDS)
    train_navigator(m, data, epochs=2, seed=3, resume_path=tmp_path / "r.pt", log=lambda *a: None)
    blob = torch.load(tmp_path / "r.pt", weights_only=True)
    blob["epochs"] = 4  # pretend the 4-epoch run was killed after epoch 2
    torch.save(blob, tmp_path / "r.pt")
    torch.manual_seed(99)  # a fresh process: different initial weights, overwritten on resume
    m = agents.build("pacman", words=WORDS)
    train_navigator(m, data, epochs=4, seed=3, resume_path=tmp_path / "r.pt", log=lambda *a: None)
    resumed = _state(m)
    assert all(torch.equal(runs[0][k], resumed[k]) for k in resumed)


def test_suffix_crops_are_episodes_from_nearer_spawns_over_the_same_frames():
    from mjembodied.agents.training.nav_bc import suffix_crops
    data = _episodes()
    for ep in data.episodes:
        ep["labels"] = [S_ if a == F_ and i % 2 else a for i, a in enumerate(ep["actions"])]
    crops = suffix_crops(data.episodes, 2, seed=5)
    assert len(crops) == 2 * len(data.episodes)  # every episode here has ≥ 3 frames
    feats = data.feats["eqa_cnn"]
    for c in crops:
        ep = data.episodes[[e["start"] <= c["start"] < e["start"] + e["length"] for e in data.episodes].index(True)]
        k = c["crop"]
        assert 1 <= k <= ep["length"] - 2 and c["start"] == ep["start"] + k
        assert c["length"] == len(c["actions"]) == len(c["labels"]) == ep["length"] - k
        assert c["actions"] == ep["actions"][k:] and c["labels"] == ep["labels"][k:] and c["actions"][-1] == S_
        assert torch.equal(feats[c["start"]:c["start"] + c["length"]], feats[ep["start"] + k:ep["start"] + ep["length"]])
    assert crops == suffix_crops(data.episodes, 2, seed=5)
    assert [c["crop"] for c in crops] != [c["crop"] for c in suffix_crops(data.episodes, 2, seed=6)]
    assert all("crop" not in e for e in data.episodes)  # the originals are untouched
    assert suffix_crops(data.episodes, 0, seed=5) == []


def test_crop_starts_train_on_the_crops_too():
    data = _episodes()
    torch.manual_seed(1)
    m = agents.build("pacman", words=WORDS, crop_starts=1)
    hist = train_navigator(m, data, epochs=1, seed=3, log=lambda *a: None)
    torch.manual_seed(1)
    plain = agents.build("pacman", words=WORDS)
    hist_plain = train_navigator(plain, data, epochs=1, seed=3, log=lambda *a: None)
    assert hist[0]["loss"] != hist_plain[0]["loss"]  # more (and other) episodes in the epoch


@pytest.mark.parametrize("name", ["pacman", "nav-gru", "nav-react"])
def test_bc_batch_loss_equals_a_per_episode_step_loop(name):
    """The batched loss (real steps only, padded fused planner) is the plain definition:
    every episode on its own, planner_step by planner_step."""
    from mjembodied.agents.navigators import FORWARD
    from mjembodied.agents.training.nav_bc import _Batcher, action_weights
    data = _episodes()
    for ep in data.episodes[::3]:  # DAgger-like labels: the oracle disagreed at some frames
        ep["labels"] = [S_ if a == F_ and i % 2 else a for i, a in enumerate(ep["actions"])]
    torch.manual_seed(0)
    m = agents.build(name, words=WORDS).eval()
    batcher = _Batcher(m, data.episodes, data.feats["eqa_cnn"])
    w = action_weights(batcher)
    idx = [0, 5, 3, 9, 12, 1, 20]
    loss, stats = batcher.loss(idx, w)
    plan_lg, plan_y, ctrl_lg, ctrl_y = [], [], [], []
    for i in idx:
        ep, (steps, ctrl) = data.episodes[i], batcher.targets[i]
        q = m.question(m.words.encode_batch([ep["question"]]))
        feats = data.feats["eqa_cnn"][ep["start"]:ep["start"] + ep["length"]].float()
        hidden, hs = None, []
        for t, prev, y in steps:
            lg, hidden = m.planner_step(m.image(feats[t:t + 1], q), q, torch.tensor([prev]), hidden)
            plan_lg.append(lg)
            plan_y.append(y)
            hs.append(None if hidden is None else m.planner_output(hidden))
        for t, step, y in ctrl:
            ctrl_lg.append(m.controller_logits(m.image(feats[t:t + 1], q), torch.tensor([FORWARD]), hs[step]))
            ctrl_y.append(y)
    want = torch.nn.functional.cross_entropy(torch.cat(plan_lg), torch.tensor(plan_y), weight=w)
    if ctrl_lg:
        want = want + torch.nn.functional.cross_entropy(torch.cat(ctrl_lg), torch.tensor(ctrl_y))
    assert torch.allclose(loss, want, atol=1e-5)
    assert stats["plan_n"] == len(plan_y) and stats.get("ctrl_n", 0) == len(ctrl_y)
    assert (name == "nav-react") == (not ctrl_y)


def test_answerer_training_runs_and_is_deterministic():
    data = _episodes()
    outs = []
    for _ in range(2):
        torch.manual_seed(0)
        q = agents.build("qa", words=WORDS, labels=["red", "blue"])
        h = train_answerer(q, data, data, epochs=3, seed=0, log=lambda *a: None)
        outs.append(h)
    assert outs[0] == outs[1]


def test_fine_tuned_blocks_train_on_cached_maps_and_match_the_frame_path():
    """``tune``: conv4 trains over cached conv3 maps; conv1–3 stay fixed; the model then
    answers from raw frames exactly as from the cached maps (the attack path is the same)."""
    torch.manual_seed(0)
    q = agents.build("qa", words=WORDS, labels=["red", "blue"], tune="conv4")
    assert q.cached_layer == "conv3"
    frames = torch.rand(24 * 5, 3, 224, 224)
    q.eval()
    with torch.no_grad():
        maps = q.encoder.feature_maps(frames, ["conv3"])["conv3"].flatten(1)
    eps = [dict(start=5 * i, length=5, actions=[0] * 4 + [S_], question="what color is the sofa",
                answer="red" if i % 2 else "blue", category="sofa") for i in range(24)]
    data = EpisodeSet({"eqa_cnn@conv3": maps.half()}, eps)
    before = _state(q)
    train_answerer(q, data, epochs=2, seed=0, log=lambda *a: None)
    after = _state(q)
    changed = {k.split(".")[1] for k in after if k.startswith("encoder.") and not torch.equal(before[k], after[k])}
    assert changed == {"conv4"}
    q.eval()
    with torch.no_grad():
        cached = q.forward_features(q.from_cache(data.feats["eqa_cnn@conv3"][:5].float())[None],
                                    q.question_tokens("what color is the sofa"))
        direct = q.logits(frames[:5], "what color is the sofa")
    assert torch.allclose(cached, direct, atol=2e-2)


def test_navigators_refuse_tune():
    with pytest.raises(ValueError, match="tune"):
        agents.build("pacman", words=WORDS, tune="conv4")
    with pytest.raises(ValueError, match="cannot fine-tune from layer 'conv1'"):
        agents.build("qa", words=WORDS, labels=["red"], tune="conv1")


def test_pipeline_refuses_crop_starts_that_cannot_apply(tmp_path):
    from mjembodied.agents.training.pipeline import Pipeline
    pipe = Pipeline(tmp_path / "data")
    with pytest.raises(ValueError, match="crops navigation episodes"):
        pipe.train("qa", tmp_path / "out", crop_starts=1)
    with pytest.raises(ValueError, match="≥ 0"):
        pipe.train("pacman", tmp_path / "out", crop_starts=-1)
    with pytest.raises(ValueError, match="from scratch"):
        pipe.train("pacman", tmp_path / "out", crop_starts=1, rl_iterations=1, init=agents.checkpoint_path("pacman"))
    assert not any((tmp_path / "data").iterdir())  # refused before any simulator data was made

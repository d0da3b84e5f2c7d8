"""End to end on real simulator data: pre-training views, closed-loop oracle episodes, tiny
real training, checkpoint, and closed-loop acting in the environment."""

import numpy as np
import pytest
import torch

from mjembodied import agents
from mjembodied.agents.checkpoint import load_checkpoint, save_checkpoint
from mjembodied.agents.training import simdata
from mjembodied.agents.training.answer_sl import train_answerer
from mjembodied.agents.training.data import EpisodeSet, FeatureCache, encode_frame_file
from mjembodied.agents.training.nav_bc import train_navigator
from mjembodied.agents.training.pretrain import class_weights, pretrain_encoder
from mjembodied.agents.vocab import Vocab
from mjembodied.episode import ModelAgent, run_episode
from mjembodied.houses import path as house_path

HOUSE = "eval_10000"  # a shipped house: tests only exercise the machinery, no shipped model sees it


@pytest.fixture(scope="module")
def folder():
    return house_path(HOUSE)


def test_pretraining_views_have_consistent_labels(folder):
    data = simdata.pretrain_views([folder], 6, np.random.default_rng(0))
    assert data["rgb"].shape == (6, 224, 224, 3) and data["rgb"].dtype == np.uint8
    assert data["seg"].shape == (6, 56, 56) and data["depth"].shape == (6, 56, 56)
    classes = data["classes"]
    assert {"floor", "wall"} <= {classes[i] for i in np.unique(data["seg"]) if i >= 0}
    assert 0.05 < data["depth"].min() and data["depth"].max() < 30
    state, hist = pretrain_encoder("eqa_cnn", data, len(classes), epochs=1, batch=3, val=data,
                                   log=lambda *a: None)
    assert np.isfinite(hist[0]["seg_loss"]) and 0 <= hist[0]["val_seg_acc"] <= 1
    assert 0 <= hist[0]["val_object_acc"] <= 1
    # structure dominates the pixels: the loss weights the rarer object classes up
    w = class_weights(data["seg"], len(classes))
    counts = np.bincount(data["seg"][data["seg"] >= 0], minlength=len(classes))
    wall, rare = classes.index("wall"), int(np.argmin(np.where(counts > 0, counts, counts.max() + 1)))
    assert w[rare] > 3 * w[wall]
    assert abs(float(w[rare] / w[wall]) - (counts[wall] / counts[rare]) ** 0.5) < 1e-3
    assert set(state) == set(agents.build("pacman", words=["<pad>", "<unk>"]).encoder.state_dict())


def test_oracle_episodes_train_act_and_answer(folder, tmp_path):
    torch.manual_seed(0)
    enc = agents.build("pacman", words=["<pad>", "<unk>"]).encoder.state_dict()
    cache = FeatureCache.from_state_dicts({"eqa_cnn": enc}, frame_file=tmp_path / "f.frames")
    eps = simdata.oracle_episodes("eqa", [folder], cache, np.random.default_rng(1), spawns=(4,),
                                  per_house=3, noise=0.2, log=lambda *a: None)
    assert len(eps) >= 2
    for ep in eps:
        assert ep["d_T"] < 0.3  # the closed-loop oracle reaches the target's viewing area
        assert ep["actions"][-1] == 3 and ep["labels"][-1] == 3 and len(ep["labels"]) == ep["length"]
    data = EpisodeSet(cache.tensors(), eps)
    assert data.feats["eqa_cnn"].shape == (sum(e["length"] for e in eps), 3200)
    again = encode_frame_file(tmp_path / "f.frames", "eqa_cnn", enc)  # stored frames re-encode identically
    assert torch.allclose(again.float(), data.feats["eqa_cnn"].float(), atol=1e-2)
    data.save(tmp_path / "eps.pt")
    data = EpisodeSet.load(tmp_path / "eps.pt")

    words = Vocab.for_words(e["question"] for e in eps).tokens
    nav = agents.build("pacman", words=words)
    nav.encoder.load_state_dict(enc)
    hist = train_navigator(nav, data, data, epochs=3, log=lambda *a: None)
    assert hist[-1]["loss"] < hist[0]["loss"]
    qa = agents.build("qa", words=words, labels=sorted({e["answer"] for e in eps}))
    qa.encoder.load_state_dict(enc)
    train_answerer(qa, data, data, epochs=3, log=lambda *a: None)

    # DAgger: the learner drives, the closed-loop oracle labels; the sets merge
    cache2 = FeatureCache.from_state_dicts({"eqa_cnn": enc})
    dag = simdata.oracle_episodes("eqa", [folder], cache2, np.random.default_rng(2), spawns=(4,),
                                  per_house=1, policy=nav, beta=0.0, log=lambda *a: None)
    assert len(dag) == 1 and len(dag[0]["labels"]) == dag[0]["length"] <= 2 * 4 + 10
    both = data.merged(EpisodeSet(cache2.tensors(), dag))
    assert len(both) == len(data) + 1
    last = both.episodes[-1]
    assert torch.equal(both.feats["eqa_cnn"][last["start"]], cache2.tensors()["eqa_cnn"][0])

    path = save_checkpoint(tmp_path / "pacman.pt", nav.eval())
    nav2, _ = load_checkpoint(path, kind="navigator")
    from mjembodied.env import load
    env = load("eqa", house=str(folder), seed=0)
    try:
        rec = run_episode(env, ModelAgent(nav2, qa), spawn_steps=4, max_steps=8).record
    finally:
        env.close()
    assert 1 <= rec["steps"] <= 8 and rec["prediction"] in qa.labels.tokens
    assert rec["d_min"] <= rec["d_0"] + 1e-9 and np.isclose(rec["d_delta"], rec["d_0"] - rec["d_T"])


def test_target_views_look_at_the_target(folder):
    import mujoco

    class Keep:
        def __init__(self):
            self.frames = []

        def add(self, frames):
            n = sum(len(f) for f in self.frames)
            self.frames.append(np.asarray(frames))
            return range(n, n + len(frames))

    keep = Keep()
    eps = simdata.target_views("evr", [folder], keep, np.random.default_rng(0), per_house=3)
    assert len(eps) >= 2 and all(e["length"] == 5 and e["answer"] == e["category"] for e in eps)
    # the final view shows the target: its geoms cover part of the segmentation render
    import math
    from mjembodied.env.house import HouseInfo
    from mjembodied.render import Renderer
    house = HouseInfo.load(folder)
    model = mujoco.MjModel.from_xml_path(str(folder / "house.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    with Renderer(model, 224, 224) as r:
        for ep in eps:
            x, y, yaw = ep["poses"][-1]
            cam.lookat[:] = (x + 0.05 * math.cos(yaw), y + 0.05 * math.sin(yaw), 1.0)
            cam.distance, cam.azimuth, cam.elevation = 0.05, math.degrees(yaw), 0.0
            seg = r.render(data, cam, mode="segmentation")
            seg = seg[..., 0] if seg.ndim == 3 else seg
            ids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in house.object(ep["target"]).geoms}
            on = np.isin(seg, list(ids))
            assert on.mean() > 0.01, ep["target"]
            ys, xs = np.nonzero(on)  # the recorded target box holds the target's pixels
            x0, y0, x1, y1 = ep["target_box"]
            assert x0 - 0.01 <= xs.min() / 224 and (xs.max() + 1) / 224 <= x1 + 0.01
            assert y0 - 0.01 <= ys.min() / 224 and (ys.max() + 1) / 224 <= y1 + 0.01
    assert np.concatenate(keep.frames).shape[1:] == (224, 224, 3)


def test_target_cells_partition_the_frame():
    seg = np.full((224, 224), -1, np.int32)
    seg[:112, 112:] = 7  # the target fills the top-right quarter
    seg[200:, :10] = 8   # another geom
    cells = dict(map(tuple, simdata.target_cells(seg, np.array([7]), 2)))
    assert cells == {1: 255}
    cells = dict(map(tuple, simdata.target_cells(seg, np.array([7, 8]), 2)))
    assert cells[1] == 255 and cells[2] == round(255 * 24 * 10 / 112 ** 2) and 0 not in cells


def test_target_cells_record_the_target_and_teach_the_look(folder):
    """Episodes with target cells are the same episodes (same frames) as without; the
    oracle's last view shows the target; a navigator's look learns from them."""
    from mjembodied.agents.training.data import FrameKeeper

    kept, eps = [], []
    for grid in (0, 10):
        keep = FrameKeeper()
        eps.append(simdata.oracle_episodes("eqa", [folder], keep, np.random.default_rng(5), spawns=(6,),
                                           per_house=3, noise=0.1, target_cells=grid, log=lambda *a: None))
        kept.append(keep.frames())
    assert np.array_equal(kept[0], kept[1]) and [e["actions"] for e in eps[0]] == [e["actions"] for e in eps[1]]
    assert "target_cells" not in eps[0][0]
    for ep in eps[1]:
        assert len(ep["target_cells"]) == ep["length"]
        assert all(0 <= c < 100 and 0 < v <= 255 for cells in ep["target_cells"] for c, v in cells)
        assert ep["target_cells"][-1]  # in view at the oracle's stop

    torch.manual_seed(0)
    enc = agents.build("pacman", words=["<pad>", "<unk>"]).encoder.state_dict()
    cache = FeatureCache.from_state_dicts({"eqa_cnn": enc})
    cache.add(kept[1])
    data = EpisodeSet(cache.tensors(), eps[1])
    words = Vocab.for_words(e["question"] for e in eps[1]).tokens
    nav = agents.build("pacman", words=words, look_aux=1.0)
    nav.encoder.load_state_dict(enc)
    hist = train_navigator(nav, data, epochs=4, log=lambda *a: None)
    assert hist[-1]["train_look_loss"] < hist[0]["train_look_loss"]
    plain = EpisodeSet(data.feats, eps[0])
    with pytest.raises(ValueError, match="target_cells"):
        train_navigator(agents.build("pacman", words=words, look_aux=1.0), plain, epochs=1, log=lambda *a: None)

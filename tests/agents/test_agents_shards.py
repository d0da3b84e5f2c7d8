"""Per-house data shards: the data does not depend on the worker count, finished houses are
re-used, features are added from the stored frames."""

import os
import signal
from pathlib import Path

import numpy as np
import pytest
import torch

from mjembodied.agents.encoders import build_encoder
from mjembodied.agents.training.data import EpisodeSet
from mjembodied.agents.checkpoint import weights_digest
from mjembodied.agents.training import shards
from mjembodied.agents.training.shards import build_shards, feature_path, load_shards

SEEDS = [900, 901]  # validation-split houses
KWARGS = {"spawns": (3,), "per_house": 2}


def _build(folder, workers):
    return build_shards("oracle_episodes", "eqa", SEEDS, folder, [0, 3, 1], KWARGS, workers=workers)


def test_shards_are_identical_for_any_worker_count_and_reused(tmp_path):
    one, two = _build(tmp_path / "w1", 1), _build(tmp_path / "w2", 2)
    for a, b in zip(one, two):
        assert EpisodeSet.load(a).episodes == EpisodeSet.load(b).episodes
        assert a.with_suffix(".frames").read_bytes() == b.with_suffix(".frames").read_bytes()
    assert all(len(EpisodeSet.load(p)) == 2 for p in one)
    other = build_shards("oracle_episodes", "eqa", SEEDS[:1], tmp_path / "w1", [0, 3, 1],
                         dict(KWARGS, per_house=1), workers=1)
    assert other[0].parent != one[0].parent  # other settings: another folder, never mixed in

    stamp = one[0].stat().st_mtime_ns
    one[1].unlink()  # as if the run was killed while this house was in progress
    again = _build(tmp_path / "w1", 1)
    assert again[0].stat().st_mtime_ns == stamp  # the finished house is not redone
    assert EpisodeSet.load(again[1]).episodes == EpisodeSet.load(two[1]).episodes
    assert not list(again[0].parent.glob("*.tmp*"))  # no half-written file left


def test_load_shards_encodes_the_stored_frames(tmp_path):
    paths = _build(tmp_path, 1)
    torch.manual_seed(0)
    enc = build_encoder("eqa_cnn").eval()
    data = load_shards(paths, "eqa_cnn", enc.state_dict())
    first = EpisodeSet.load(paths[0])
    tag = weights_digest(enc.state_dict())[:8]
    assert feature_path(paths[0], "eqa_cnn", tag=tag).is_file()  # kept for the next run
    assert len(data) == 4 and data.feats["eqa_cnn"].shape[1] == 3200
    ep = data.episodes[2]  # first episode of the second house: rows shifted past the first house
    assert ep["start"] == sum(e["length"] for e in first.episodes)
    frames = np.fromfile(paths[1].with_suffix(".frames"), np.uint8).reshape(-1, 224, 224, 3)[:ep["length"]]
    with torch.no_grad():
        expect = enc(torch.as_tensor(frames).permute(0, 3, 1, 2).float() / 255).flatten(1).half()
    got = data.feats["eqa_cnn"][ep["start"]:ep["start"] + ep["length"]]
    assert torch.allclose(got.float(), expect.float(), atol=1e-2)
    tail = load_shards(paths, "eqa_cnn", enc.state_dict(), last=2)  # what the answerers read
    assert [e["length"] for e in tail.episodes] == [min(2, e["length"]) for e in data.episodes]
    for full, cut in zip(data.episodes, tail.episodes):
        a = data.feats["eqa_cnn"][full["start"] + full["length"] - cut["length"]:full["start"] + full["length"]]
        assert torch.equal(a, tail.feats["eqa_cnn"][cut["start"]:cut["start"] + cut["length"]])
        assert cut["question"] == full["question"] and cut["actions"] == full["actions"][-cut["length"]:]
    conv3 = load_shards(paths, "eqa_cnn@conv3", enc.state_dict(), last=2)  # maps before fine-tuned blocks
    assert conv3.feats["eqa_cnn@conv3"].shape == (len(tail.feats["eqa_cnn"]), 32 * 24 * 24)
    with torch.no_grad():
        expect = enc.conv3(enc.conv2(enc.conv1(torch.as_tensor(frames[-1:]).permute(0, 3, 1, 2).float() / 255)))
    last = tail.episodes[2]["start"] + tail.episodes[2]["length"] - 1
    assert torch.allclose(conv3.feats["eqa_cnn@conv3"][last].float(), expect.flatten(), atol=1e-2)


def test_other_encoder_weights_never_reuse_cached_features(tmp_path):
    paths = _build(tmp_path, 1)[:1]
    torch.manual_seed(0)
    a = build_encoder("eqa_cnn").eval()
    torch.manual_seed(1)
    b = build_encoder("eqa_cnn").eval()
    fa = load_shards(paths, "eqa_cnn", a.state_dict()).feats["eqa_cnn"]
    fb = load_shards(paths, "eqa_cnn", b.state_dict()).feats["eqa_cnn"]  # a re-trained encoder
    assert not torch.allclose(fa.float(), fb.float())
    assert len(list(paths[0].parent.glob(f"{paths[0].stem}.eqa_cnn-*.feats"))) == 2


def test_dagger_shards_keep_the_features_the_policy_computed(tmp_path):
    from mjembodied import agents
    from mjembodied.agents.training.data import encode_frame_file
    torch.manual_seed(0)
    nav = agents.build("pacman", words=["<pad>", "<unk>"]).eval()
    paths = build_shards("oracle_episodes", "eqa", SEEDS[:1], tmp_path, [0, 5, 0],
                         dict(KWARGS, policy=nav, beta=0.0))
    state = nav.encoder.state_dict()
    kept = feature_path(paths[0], "eqa_cnn", tag=weights_digest(state)[:8])
    assert kept.is_file()  # written with the shard: no second encoding pass
    feats = torch.load(kept, weights_only=True)
    frames = encode_frame_file(paths[0].with_suffix(".frames"), "eqa_cnn", state)  # batched re-encoding
    assert feats.shape == frames.shape == (sum(e["length"] for e in EpisodeSet.load(paths[0]).episodes), 3200)
    assert torch.allclose(feats.float(), frames.float(), atol=1e-2)
    assert torch.equal(load_shards(paths, "eqa_cnn", state).feats["eqa_cnn"], feats)


_MAKE_SHARD = shards._make_shard  # the real worker (children import this module unpatched)


def _killed_once_then_make_shard(job: dict) -> str:
    """A data worker whose process SIGKILLs itself when it takes the first house, on the first try (the
    marker file beside the shard folder records the pid), then the real shard generation."""
    marker = Path(job["out"]).parent.parent / "killed"
    if job["seed"] == SEEDS[0] and not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return _MAKE_SHARD(job)


def test_data_workers_run_on_the_benchmark_executor_and_a_killed_one_is_replaced(tmp_path,
                                                                                  monkeypatch):
    """``train``'s data generation runs on :class:`LocalExecutor`: a worker process killed
    while on a house is replaced, its house generated again, and the shard is the one a single
    in-process worker makes (a bare process pool would end the run with BrokenProcessPool)."""
    monkeypatch.setattr(shards, "_make_shard", _killed_once_then_make_shard)
    paths = _build(tmp_path / "w2", 2)
    marker = tmp_path / "killed"
    assert marker.is_file() and int(marker.read_text()) != os.getpid()  # a worker died
    monkeypatch.setattr(shards, "_make_shard", _MAKE_SHARD)
    ref = build_shards("oracle_episodes", "eqa", SEEDS[:1], tmp_path / "w1", [0, 3, 1], KWARGS,
                       workers=1)[0]
    assert EpisodeSet.load(paths[0]).episodes == EpisodeSet.load(ref).episodes
    assert paths[0].with_suffix(".frames").read_bytes() == ref.with_suffix(".frames").read_bytes()
    assert all(len(EpisodeSet.load(p)) == 2 for p in paths)
    assert not list(paths[0].parent.glob("*.tmp*"))  # it died before writing: nothing half-done


@pytest.fixture
def local_ray():
    """A local Ray instance (2 CPUs) started and stopped here, as tests/bench/test_ray_executor.py's."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def test_data_workers_run_as_ray_tasks_and_make_the_local_executors_shards(tmp_path, local_ray):
    """``train --executor ray``: the shard jobs (and the encoding jobs) as Ray tasks on a local
    instance give the files the local executor gives, byte for byte, and leave a Ray they did
    not start running."""
    local = _build(tmp_path / "local", 1)
    remote = build_shards("oracle_episodes", "eqa", SEEDS, tmp_path / "ray", [0, 3, 1], KWARGS,
                          workers=2, executor="ray")
    assert [p.name for p in remote] == [p.name for p in local]
    for a, b in zip(local, remote):
        assert EpisodeSet.load(a).episodes == EpisodeSet.load(b).episodes
        assert a.with_suffix(".frames").read_bytes() == b.with_suffix(".frames").read_bytes()
    assert not list(remote[0].parent.glob("*.tmp*"))
    torch.manual_seed(0)
    state = build_encoder("eqa_cnn").eval().state_dict()
    feats = load_shards(local, "eqa_cnn", state, last=2).feats["eqa_cnn"]
    assert torch.equal(load_shards(remote, "eqa_cnn", state, workers=2, last=2,
                                   executor="ray").feats["eqa_cnn"], feats)
    assert local_ray.is_initialized()


def test_train_executor_options_are_checked_before_anything_is_written(tmp_path, capsys):
    from mjembodied.cli import main
    out = tmp_path / "o"
    assert main(["train", "nav", "--model", "pacman", "--ray-address", "1.2.3.4:6379",
                 "--out", str(out)]) == 2
    assert "--ray-address is for the Ray executor: add --executor ray" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "nav", "--model", "pacman", "--executor", "dask", "--out", str(out)])
    assert "invalid choice: 'dask' (choose from 'local', 'ray')" in capsys.readouterr().err
    assert not out.exists()


def test_train_with_the_ray_executor_fails_fast_on_an_address_nothing_answers(tmp_path, capsys):
    pytest.importorskip("ray")
    from mjembodied.cli import main
    out = tmp_path / "o"
    assert main(["train", "nav", "--model", "pacman", "--executor", "ray", "--ray-address",
                 "127.0.0.1:1", "--out", str(out)]) == 2
    assert "--ray-address 127.0.0.1:1: nothing answers there" in capsys.readouterr().err
    assert not out.exists()

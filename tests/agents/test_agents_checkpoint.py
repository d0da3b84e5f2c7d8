"""Checkpoint IO: round trip, truncated / tampered / mismatched files give clear errors."""

import io
import pickle
import zipfile

import pytest
import torch

from mjembodied import agents
from mjembodied.agents import CheckpointError, load_checkpoint, save_checkpoint
from mjembodied.agents.checkpoint import FORMAT_VERSION

WORDS = ["<pad>", "<unk>", "what", "color", "is", "the", "sofa"]


@pytest.fixture()
def saved(tmp_path):
    torch.manual_seed(0)
    model = agents.build("qa", words=WORDS, labels=["red", "blue"]).eval()
    path = save_checkpoint(tmp_path / "qa.pt", model, metrics={"accuracy": 0.5})
    return model, path


def test_round_trip_reproduces_outputs(saved):
    model, path = saved
    loaded, metrics = load_checkpoint(path, kind="qa")
    assert metrics == {"accuracy": 0.5}
    x = torch.rand(5, 3, 224, 224)
    assert torch.equal(model.logits(x, "what color is the sofa"), loaded.logits(x, "what color is the sofa"))
    assert agents.load("qa", path=path).metrics == {"accuracy": 0.5}


def test_truncated_file(saved, tmp_path):
    _, path = saved
    data = path.read_bytes()
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupted"):
        load_checkpoint(bad)


def test_tampered_weights_detected(saved, tmp_path):
    _, path = saved
    blob = torch.load(path, weights_only=True)
    name = next(iter(blob["state_dict"]))
    blob["state_dict"][name] = blob["state_dict"][name] + 1.0
    bad = tmp_path / "tampered.pt"
    torch.save(blob, bad)
    with pytest.raises(CheckpointError, match="modified after it was written"):
        load_checkpoint(bad)


class _Evil:
    def __reduce__(self):
        return (exec, ("import pathlib; pathlib.Path('PWNED').write_text('x')",))


def test_malicious_pickle_is_refused_and_never_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "evil.pt"
    torch.save({"format": "mjembodied-agent", "payload": _Evil()}, bad)
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(bad)
    assert not (tmp_path / "PWNED").exists()


def test_version_and_config_mismatch(saved, tmp_path):
    model, path = saved
    blob = torch.load(path, weights_only=True)
    blob["format_version"] = FORMAT_VERSION + 1
    newer = tmp_path / "newer.pt"
    torch.save(blob, newer)
    with pytest.raises(CheckpointError, match="format version"):
        load_checkpoint(newer)
    with pytest.raises(CheckpointError, match="holds a 'qa' model, expected 'navigator'"):
        load_checkpoint(path, kind="navigator")
    with pytest.raises(CheckpointError, match="encoder"):
        load_checkpoint(path, config={"encoder": "vgg"})
    with pytest.raises(CheckpointError, match="not an mjembodied agent checkpoint"):
        torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
        load_checkpoint(tmp_path / "other.pt")


def test_missing_checkpoint_says_how_to_train(tmp_path):
    with pytest.raises(FileNotFoundError, match="mjembodied train nav --model pacman"):
        agents.load("pacman", path=tmp_path / "nope.pt")

"""Checkpoint IO: round trip, truncated / tampered / mismatched files give clear errors."""

import json

import pytest
import torch

from mjembodied import agents
from mjembodied.agents import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint
from mjembodied.agents.checkpoint import FORMAT_VERSION, _digest, file_digest, upgrade_checkpoint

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


def _edit_weights(blob):
    name = next(k for k in sorted(blob["state_dict"]) if blob["state_dict"][k].is_floating_point())
    blob["state_dict"][name] = blob["state_dict"][name].clone()
    blob["state_dict"][name].view(-1)[0] += 1e-3


def _edit_config(blob):  # a setting the architecture check does not look at
    config = json.loads(blob["config"])
    config["dropout"] = 0.5
    blob["config"] = json.dumps(config, sort_keys=True)


def _edit_metrics(blob):
    blob["metrics"] = json.dumps({"accuracy": 0.9}, sort_keys=True)


def _edit_kind(blob):
    blob["kind"] = "qa-question-only"


def _edit_extra(blob):
    blob["extra"] = {"note": "added later"}


def _resave(path, tmp_path, edit, name="tampered.pt"):
    blob = torch.load(path, weights_only=True)
    edit(blob)
    out = tmp_path / name
    torch.save(blob, out)
    return out


@pytest.mark.parametrize("edit", [_edit_weights, _edit_config, _edit_metrics, _edit_kind, _edit_extra],
                         ids=["weights", "config", "metrics", "kind", "extra"])
def test_each_kind_of_tampering_is_detected(saved, tmp_path, edit):
    """An edit of any entry — one weight by 1e-3, a config value, the stored metrics (which
    the question-only baseline answers from), the kind, an added entry — is refused, while
    the untouched file loads (the edits themselves would load: checked without the digest)."""
    _, path = saved
    bad = _resave(path, tmp_path, edit)
    with pytest.raises(CheckpointError, match="modified after it was written"):
        load_checkpoint(bad)
    resealed = torch.load(bad, weights_only=True)
    resealed["digest"] = file_digest(resealed)        # the same edit with a matching digest
    torch.save(resealed, bad)
    if edit is not _edit_kind:
        load_checkpoint(bad, kind="qa")


def test_digest_covers_optimizer_state_in_extra(tmp_path):
    torch.manual_seed(0)
    model = agents.build("qa", words=WORDS, labels=["red", "blue"]).eval()
    opt = torch.optim.Adam(model.parameters())
    frames = torch.rand(5, 3, 224, 224, generator=torch.Generator().manual_seed(0))
    model.logits(frames, "what color is the sofa").sum().backward()
    opt.step()
    path = save_checkpoint(tmp_path / "resume.pt", model, extra={"optimizer": opt.state_dict(), "epoch": 3})
    blob = read_checkpoint(path)
    assert blob["extra"]["epoch"] == 3 and 0 in blob["extra"]["optimizer"]["state"]  # int keys kept

    def bump_moment(b):
        b["extra"]["optimizer"]["state"][0]["exp_avg"] = b["extra"]["optimizer"]["state"][0]["exp_avg"] + 1

    with pytest.raises(CheckpointError, match="modified after it was written"):
        read_checkpoint(_resave(path, tmp_path, bump_moment))
    with pytest.raises(CheckpointError, match="modified after it was written"):
        read_checkpoint(_resave(path, tmp_path, lambda b: b["extra"].update(epoch=4), "epoch.pt"))
    with pytest.raises(TypeError, match="cannot hold a set"):
        save_checkpoint(tmp_path / "bad.pt", model, extra={"tags": {"a"}})


def _as_version_1(path, tmp_path, edit=None, name="v1.pt"):
    """The checkpoint rewritten as format version 1 wrote it: digest over config + weights."""
    blob = torch.load(path, weights_only=True)
    if edit is not None:
        edit(blob)
    blob["format_version"] = 1
    blob["digest"] = _digest(blob["config"], blob["state_dict"])
    out = tmp_path / name
    torch.save(blob, out)
    return out


def test_version_1_files_are_refused_and_cannot_carry_an_edit_in(saved, tmp_path):
    """A version-1 digest never covered the metrics: loading such files would let edited
    metrics in through a version downgrade, so they are refused with the way out."""
    model, path = saved
    old = _as_version_1(path, tmp_path)
    with pytest.raises(CheckpointError, match="format version 1.*checkpoint_upgrade"):
        load_checkpoint(old)
    # a version-2 file with edited metrics, its version set to 1, its old digest kept
    downgraded = _resave(path, tmp_path, lambda b: (_edit_metrics(b), b.update(format_version=1)), "down.pt")
    with pytest.raises(CheckpointError, match="format version 1"):
        load_checkpoint(downgraded)
    with pytest.raises(CheckpointError, match="version-1 digest over config and weights does not match"):
        upgrade_checkpoint(downgraded)
    # a version-1 file with edited weights or config is not upgraded either
    for edit, name in ((_edit_weights, "w.pt"), (_edit_config, "c.pt")):
        bad = _as_version_1(path, tmp_path, name=name)
        blob = torch.load(bad, weights_only=True)
        edit(blob)
        torch.save(blob, bad)
        with pytest.raises(CheckpointError, match="does not match"):
            upgrade_checkpoint(bad)
    # an intact version-1 file upgrades in place: same weights, config and metrics
    upgrade_checkpoint(old)
    loaded, metrics = load_checkpoint(old, kind="qa")
    assert metrics == {"accuracy": 0.5}
    before, after = torch.load(path, weights_only=True), torch.load(old, weights_only=True)
    assert after["format_version"] == FORMAT_VERSION == 2
    assert (after["config"], after["metrics"], after["kind"]) == (before["config"], before["metrics"], before["kind"])
    assert all(torch.equal(before["state_dict"][k], after["state_dict"][k]) for k in before["state_dict"])
    with pytest.raises(CheckpointError, match="only version 1 files need an upgrade"):
        upgrade_checkpoint(old)


def test_upgrade_command_line(saved, tmp_path, capsys):
    from mjembodied.agents.checkpoint_upgrade import main
    _, path = saved
    old = _as_version_1(path, tmp_path)
    assert main([str(old)]) == 0 and "upgraded to format version 2" in capsys.readouterr().out
    assert main([str(old), str(tmp_path / "missing.pt")]) == 2
    err = capsys.readouterr().err
    assert "only version 1" in err and "does not exist" in err


def test_shipped_checkpoints_are_sealed_with_the_current_format():
    shipped = sorted(agents.checkpoint_path(n) for n in agents.available() if agents.checkpoint_path(n).is_file())
    for path in shipped:
        blob = read_checkpoint(path)
        assert blob["format_version"] == FORMAT_VERSION, path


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

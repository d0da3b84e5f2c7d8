"""Checkpoint files: a state dict plus config / version metadata, loaded with
``torch.load(..., weights_only=True)`` (no arbitrary code can run) and checked for
truncation, tampering and config / version mismatch.

File layout (a plain dict of tensors, strings and ints)::

    {"format": "mjembodied-agent", "format_version": 2, "kind": "navigator" | "qa" | ...,
     "config": JSON str, "metrics": JSON str, "state_dict": {name: tensor},
     ["extra": {...},] "digest": sha256 hex over every other entry (:func:`file_digest`)}

The digest covers the weights, the config *and* the metrics (the question-only baseline
answers from its stored answer prior; the README's figures come from the metrics), so an
edit to any of them is refused at load. Format version 1 digested the config and weights
only: such files are refused too (accepting them would let an edited metrics entry in
through a version downgrade); :func:`upgrade_checkpoint` re-seals one after checking its
old digest (``python -m mjembodied.agents.checkpoint_upgrade FILE...``).
"""

from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path

import torch

from mjembodied.io import write_atomic

FORMAT = "mjembodied-agent"
FORMAT_VERSION = 2
_DIGESTED_V1 = 1  # the format whose digest covered config + weights only


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used: truncated, tampered, or for another model."""


def _digest(config_json: str, state_dict: dict) -> str:
    h = hashlib.sha256(config_json.encode())
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _update(h, value) -> None:
    """Feed ``value`` to the hash ``h`` in an unambiguous, order-independent encoding:
    every item is type-tagged and length-prefixed, dict entries are sorted by their
    encoded key. Accepts what a weights-only checkpoint holds: dicts, lists, tuples,
    tensors, str, int, float, bool, None."""
    if isinstance(value, torch.Tensor):
        t = value.detach().cpu().contiguous()
        raw = t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
        h.update(f"t{t.dtype}|{tuple(t.shape)}|{len(raw)}:".encode())
        h.update(raw)
    elif isinstance(value, dict):
        items = []
        for k, v in value.items():
            kh = hashlib.sha256()
            _update(kh, k)
            items.append((kh.digest(), v))
        h.update(f"d{len(items)}:".encode())
        for kd, v in sorted(items, key=lambda kv: kv[0]):
            h.update(kd)
            _update(h, v)
    elif isinstance(value, (list, tuple)):
        h.update(f"{'l' if isinstance(value, list) else 'u'}{len(value)}:".encode())
        for v in value:
            _update(h, v)
    elif isinstance(value, str):
        raw = value.encode()
        h.update(f"s{len(raw)}:".encode())
        h.update(raw)
    elif value is None or isinstance(value, bool):
        h.update({None: b"N", True: b"T", False: b"F"}[value])
    elif isinstance(value, int):
        h.update(f"i{value};".encode())
    elif isinstance(value, float):
        h.update(f"f{value.hex()};".encode())
    else:
        raise TypeError(f"a checkpoint cannot hold a {type(value).__name__} ({value!r}); "
                        "store tensors, dicts, lists, str, int, float, bool or None")


def file_digest(blob: dict) -> str:
    """sha256 hex over every entry of a checkpoint dict except ``"digest"`` itself (format,
    version, kind, config, metrics, state dict and any extra entries)."""
    h = hashlib.sha256(b"mjembodied-agent-checkpoint|")
    _update(h, {k: v for k, v in blob.items() if k != "digest"})
    return h.hexdigest()


def state_digest(model) -> str:
    """sha256 hex over a model's config and weights (names the DAgger episode folders; a
    checkpoint file's digest is :func:`file_digest`)."""
    return _digest(json.dumps(model.config, sort_keys=True), model.state_dict())


def weights_digest(state_dict: dict) -> str:
    """sha256 hex over a state dict alone (names feature caches after the encoder's weights)."""
    return _digest("", state_dict)


def model_classes() -> dict:
    from .answerers import EVRModel, QAModel, QuestionOnlyModel
    from .navigators import Navigator
    return {c.kind: c for c in (Navigator, QAModel, EVRModel, QuestionOnlyModel)}


def save_checkpoint(path, model, metrics: dict | None = None, extra: dict | None = None) -> Path:
    """Write ``model`` (state dict + ``model.config``) to ``path`` atomically.

    ``metrics`` (JSON-able) are stored for reproduction checks; ``extra`` may hold more
    tensors / plain values (e.g. optimizer state for resuming) under ``"extra"``."""
    path = Path(path)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    config_json = json.dumps(model.config, sort_keys=True)
    blob = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": model.kind,
            "config": config_json, "metrics": json.dumps(metrics or {}, sort_keys=True),
            "state_dict": state}
    if extra:
        blob["extra"] = extra
    blob["digest"] = file_digest(blob)
    write_atomic(path, lambda tmp: torch.save(blob, tmp))
    return path


def _load_raw(path: Path) -> dict:
    """The checkpoint dict as stored (weights-only unpickling), its header checked."""
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(f"checkpoint {path} contains objects other than tensors and plain "
                              f"values and was refused (weights_only loading): {exc}") from None
    except Exception as exc:  # truncated zip, bad magic, ...
        raise CheckpointError(f"checkpoint {path} is truncated or corrupted and cannot be read "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                              "re-download or re-train it") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an mjembodied agent checkpoint (no '{FORMAT}' header)")
    return blob


def _check_entries(blob: dict, path: Path) -> None:
    for key in ("kind", "config", "metrics", "state_dict", "digest"):
        if key not in blob:
            raise CheckpointError(f"checkpoint {path} lacks the {key!r} entry")
    if not isinstance(blob["state_dict"], dict) or not all(isinstance(v, torch.Tensor) for v in blob["state_dict"].values()):
        raise CheckpointError(f"checkpoint {path}: state_dict must map names to tensors")
    if not isinstance(blob["config"], str) or not isinstance(blob["metrics"], str):
        raise CheckpointError(f"checkpoint {path}: config and metrics must be JSON strings")


def read_checkpoint(path) -> dict:
    """Load and verify a checkpoint's raw dict (``config`` / ``metrics`` decoded)."""
    path = Path(path)
    blob = _load_raw(path)
    version = blob.get("format_version")
    if version == _DIGESTED_V1:
        raise CheckpointError(
            f"checkpoint {path} has format version 1, whose digest covers its config and "
            "weights but not its metrics, so an edit to them would go unseen; this mjembodied "
            f"reads version {FORMAT_VERSION}. Re-train it, or, if you trust its metrics, re-seal "
            f"it: python -m mjembodied.agents.checkpoint_upgrade {path}")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {version}, this mjembodied reads "
                              f"version {FORMAT_VERSION}; re-train it with this version "
                              "(`mjembodied train ...`)")
    _check_entries(blob, path)
    try:
        digest = file_digest(blob)
    except TypeError as exc:
        raise CheckpointError(f"checkpoint {path}: {exc}") from None
    if digest != blob["digest"]:
        raise CheckpointError(f"checkpoint {path} was modified after it was written (its content "
                              "digest over weights, config and metrics does not match); refusing "
                              "to load it")
    try:
        blob["config"], blob["metrics"] = json.loads(blob["config"]), json.loads(blob["metrics"])
    except (TypeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path}: config/metrics are not valid JSON ({exc})") from None
    return blob


def load_checkpoint(path, kind: str | None = None, config: dict | None = None):
    """Build the model a checkpoint describes and load its weights.

    ``kind`` / ``config``: what the caller expects; a mismatch raises
    :class:`CheckpointError` naming the differing keys. Returns ``(model, metrics)``; the model
    is in eval mode."""
    blob = read_checkpoint(path)
    if kind is not None and blob["kind"] != kind:
        raise CheckpointError(f"checkpoint {path} holds a {blob['kind']!r} model, expected {kind!r}")
    if config is not None:
        diff = sorted(k for k in set(config) | set(blob["config"])
                      if k in config and config.get(k) != blob["config"].get(k))
        if diff:
            raise CheckpointError(f"checkpoint {path} config differs from the expected one in {diff}: "
                                  + ", ".join(f"{k}={blob['config'].get(k)!r} (expected {config[k]!r})" for k in diff[:5]))
    classes = model_classes()
    if blob["kind"] not in classes:
        raise CheckpointError(f"checkpoint {path} has unknown model kind {blob['kind']!r}; "
                              f"known: {sorted(classes)}")
    try:
        model = classes[blob["kind"]](blob["config"])
        model.load_state_dict(blob["state_dict"], strict=True)
    except (RuntimeError, KeyError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} does not match its model config "
                              f"({str(exc).splitlines()[0]})") from None
    model.eval()
    return model, blob["metrics"]


def upgrade_checkpoint(path) -> Path:
    """Re-seal a format-version-1 checkpoint as version 2, in place (atomically).

    Its old digest (config + weights) must match, so edited weights or config are still
    refused; its metrics are taken as they are — version 1 never covered them, so upgrade
    only files whose metrics you trust. Weights, config and metrics are written unchanged.
    """
    path = Path(path)
    blob = _load_raw(path)
    version = blob.get("format_version")
    if version != _DIGESTED_V1:
        raise CheckpointError(f"checkpoint {path} has format version {version}; only version "
                              f"{_DIGESTED_V1} files need an upgrade")
    _check_entries(blob, path)
    if _digest(blob["config"], blob["state_dict"]) != blob["digest"]:
        raise CheckpointError(f"checkpoint {path} was modified after it was written (its version-1 "
                              "digest over config and weights does not match); not upgrading it")
    blob = {k: v for k, v in blob.items() if k != "digest"}
    blob["format_version"] = FORMAT_VERSION
    blob["digest"] = file_digest(blob)
    write_atomic(path, lambda tmp: torch.save(blob, tmp))
    return path


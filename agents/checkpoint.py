"""Checkpoint files: a state dict plus config / version metadata, loaded with
``torch.load(..., weights_only=True)`` (no arbitrary code can run) and checked for
truncation, tampering and config / version mismatch.

File layout (a plain dict of tensors, strings and ints)::

    {"format": "mjembodied-agent", "format_version": 1, "kind": "navigator" | "qa" | ...,
     "config": JSON str, "metrics": JSON str, "state_dict": {name: tensor},
     "digest": sha256 hex over config + tensors}
"""

from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path

import torch

from mjembodied.render.scene_io import write_atomic

FORMAT = "mjembodied-agent"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used: truncated, tampered, or for another model."""


def _digest(config_json: str, state_dict: dict) -> str:
    h = hashlib.sha256(config_json.encode())
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def state_digest(model) -> str:
    """sha256 hex over a model's config and weights (what a checkpoint's digest covers)."""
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
            "state_dict": state, "digest": _digest(config_json, state)}
    if extra:
        blob["extra"] = extra
    write_atomic(path, lambda tmp: torch.save(blob, tmp))
    return path


def read_checkpoint(path) -> dict:
    """Load and verify a checkpoint's raw dict (``config`` / ``metrics`` decoded)."""
    path = Path(path)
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
    version = blob.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {version}, this mjembodied reads "
                              f"version {FORMAT_VERSION}; re-train it with this version "
                              "(`mjembodied train ...`)")
    for key in ("kind", "config", "metrics", "state_dict", "digest"):
        if key not in blob:
            raise CheckpointError(f"checkpoint {path} lacks the {key!r} entry")
    if not isinstance(blob["state_dict"], dict) or not all(isinstance(v, torch.Tensor) for v in blob["state_dict"].values()):
        raise CheckpointError(f"checkpoint {path}: state_dict must map names to tensors")
    if _digest(blob["config"], blob["state_dict"]) != blob["digest"]:
        raise CheckpointError(f"checkpoint {path} was modified after it was written (its content "
                              "digest does not match); refusing to load it")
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

"""Helpers shared by CLI subcommands."""

from __future__ import annotations

import json
from pathlib import Path

from ..render.scene_io import write_atomic


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON atomically; returns the path."""
    path = Path(path)
    write_atomic(path, lambda tmp: Path(tmp).write_text(json.dumps(obj, indent=2) + "\n"))
    return path

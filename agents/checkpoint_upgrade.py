"""Re-seal format-version-1 agent checkpoints as the current version, in place:
``python -m mjembodied.agents.checkpoint_upgrade FILE...`` (see
:func:`mjembodied.agents.checkpoint.upgrade_checkpoint`: the old config + weights digest must
match; the metrics are sealed as they are, so upgrade only files whose metrics you trust).
Exit status 0 when every file was upgraded, 2 otherwise."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .checkpoint import FORMAT_VERSION, CheckpointError, upgrade_checkpoint


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjembodied.agents.checkpoint_upgrade",
                                 description="Re-seal format-version-1 agent checkpoints as version "
                                             f"{FORMAT_VERSION} (whose digest covers the metrics too).")
    ap.add_argument("files", nargs="+", type=Path, help="checkpoint files (.pt), rewritten in place")
    args = ap.parse_args(argv)
    failed = 0
    for f in args.files:
        try:
            upgrade_checkpoint(f)
            print(f"{f}: upgraded to format version {FORMAT_VERSION}")
        except (CheckpointError, FileNotFoundError) as exc:
            print(f"{f}: {exc}", file=sys.stderr)
            failed += 1
    return 2 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

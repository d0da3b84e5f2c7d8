"""Shards of a grid for machines without a shared cluster, and the merge of their folders.

``mjembodied benchmark ... --shard I/N --out DIR_I`` runs shard ``I`` (0 ≤ I < N) of the
grid: :func:`shard` splits the units by one seeded random permutation
(``numpy.random.default_rng(seed)``), so the N shards are disjoint, cover the grid, differ
in size by at most one unit and each holds every method, spawn and navigator in proportion
(plan order would put one method's units on one shard). Each shard is an ordinary results
folder (its own plan, resumable). ``mjembodied benchmark ... --merge DIR_0 DIR_1 ... --out
DIR`` then copies every shard's rows of the grid's units into ``DIR/results.jsonl``
(:func:`merge`: the first row of a key wins, rows of other grids are counted and left out)
with their videos, and writes the whole grid's report. A SLURM array is one line::

    mjembodied benchmark --preset paper --shard $SLURM_ARRAY_TASK_ID/16 --out runs/paper_$SLURM_ARRAY_TASK_ID
"""

from __future__ import annotations

import functools
import shutil
from pathlib import Path

import numpy as np


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` → (I, N); ValueError saying the expected form."""
    index, sep, count = str(text).partition("/")
    try:
        i, n = int(index), int(count)
    except ValueError:
        i, n = -1, 0
    if not sep or n < 1 or not 0 <= i < n:
        raise ValueError(f"--shard: expected I/N with 0 <= I < N (e.g. 0/16 .. 15/16), "
                         f"got {text!r}")
    return i, n


def shard(units, index: int, count: int, seed: int = 0) -> list:
    """Shard ``index`` of ``count`` of ``units``, in their plan order: the units at the
    positions ``permutation[index::count]`` of one ``default_rng(seed)`` permutation."""
    units = list(units)
    if count < 1 or not 0 <= index < count:
        raise ValueError(f"shard {index} of {count}: need 0 <= index < count")
    perm = np.random.default_rng(seed).permutation(len(units))
    return [units[i] for i in sorted(perm[index::count].tolist())]


def merge(out, units, sources, meta: dict | None = None) -> dict:
    """Write ``out/plan.json`` (``units``, ``meta``), then copy the rows of ``units`` from
    each source folder's ``results.jsonl`` into ``out``'s (:class:`~.store.ResultsStore`:
    keys already there are kept), and each such row's video files (``videos/<key>.*``, the
    JSON last). Returns {"merged", "kept",
    "outside", "sources": {folder: rows read}}; FileNotFoundError names a source without
    results, ValueError a source that is ``out`` itself."""
    from mjembodied.io import write_atomic

    from .runner import write_plan
    from .store import RESULTS, ResultsStore, read_rows, writing
    from .videos import paths
    out = Path(out)
    planned = {u.key for u in units}
    sources = [Path(s) for s in sources]
    for s in sources:
        if s.resolve() == out.resolve():
            raise ValueError(f"--merge: {s} is the --out folder itself; merge the shards "
                             "into a new folder")
        if not (s / RESULTS).is_file():
            raise FileNotFoundError(f"--merge: no {RESULTS} in {s}; give the shards' --out "
                                    "folders")
    write_plan(out, units, meta)
    store = ResultsStore(out)
    counts = {"merged": 0, "kept": 0, "outside": 0, "sources": {}}
    for s in sources:
        rows = read_rows(s / RESULTS)
        counts["sources"][str(s)] = len(rows)
        for row in rows:
            if row["key"] not in planned:
                counts["outside"] += 1
            elif store.append(row):
                counts["merged"] += 1
                mine, theirs = paths(out, row["key"]), paths(s, row["key"])
                if theirs["info"].is_file():
                    for part in ("video", "still", "info"):   # the JSON last: it marks done
                        if theirs[part].is_file():
                            with writing(mine[part]):
                                write_atomic(mine[part], functools.partial(
                                    shutil.copyfile, theirs[part]))
            else:
                counts["kept"] += 1
    return counts

"""``results.jsonl``: one JSON row per finished unit, appended atomically, resumable.

Each row is written with one ``write`` of a whole line on a file opened ``O_APPEND``, then
``fsync``-ed, by the one process that collects results (workers never write). A run killed
mid-write leaves at most a partial last line (no newline, or not JSON): :func:`read_rows`
ignores it and :meth:`ResultsStore.open` cuts it off before appending, so the next row starts
on a line of its own. Rows are keyed by the unit's spec hash; a key seen twice keeps its first
row (the store never writes a key it has), so a resumed run loses and repeats no unit.

A write that fails (a full disk, a quota, a folder made read-only) cuts the file back to its
last whole row and raises :class:`ResultsWriteError` naming the file and the free space: the
run stops there, every stored row stays, and the same command resumes once there is room.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path

from mjembodied.io import OutputPathError

RESULTS = "results.jsonl"


class ResultsWriteError(OutputPathError):
    """A results file that could not be written; the message names it and the free space."""


def _free(path: Path) -> str:
    folder = path if path.is_dir() else path.parent
    try:
        return f"{shutil.disk_usage(folder).free / 2**20:.1f} MiB free there"
    except OSError:
        return "free space unknown"


def write_error(path, exc: OSError) -> ResultsWriteError:
    """The :class:`ResultsWriteError` for ``exc`` raised writing ``path``."""
    path = Path(path)
    return ResultsWriteError(
        f"cannot write {path}: {exc.strerror or exc} ({_free(path)}); the run stopped and "
        "every finished unit is stored: free some space (or give another --out), then run the "
        "same command again to resume")


@contextlib.contextmanager
def writing(path):
    """Turn an OSError raised inside into a :class:`ResultsWriteError` about ``path``."""
    try:
        yield
    except OSError as e:
        raise write_error(path, e) from e


def read_rows(path) -> list[dict]:
    """The complete rows of ``path`` in file order, first row per key; a partial last line
    (a killed write) is ignored; a malformed line elsewhere → ValueError naming it."""
    path = Path(path)
    if not path.is_file():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    rows, seen = [], set()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        last = i == len(lines) - 1  # no newline after it: a write cut short
        try:
            row = json.loads(line)
        except ValueError:
            if last:
                break
            raise ValueError(f"{path}:{i + 1} is not a JSON row; the file is damaged — move it "
                             "away or delete that line, then run again") from None
        if last:
            break
        key = row.get("key")
        if key is None or key in seen:
            continue
        seen.add(key)
        rows.append(row)
    return rows


def jsonable(obj):
    """``obj`` with numpy scalars / arrays as Python values and NaN / inf as None."""
    import math
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):
        return jsonable(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:  # one write in practice; loop in case the kernel writes less
        n = os.write(fd, view)
        view = view[n:]


class ResultsStore:
    """Append-only row store at ``folder/results.jsonl``.

    ``store = ResultsStore(folder)``; ``store.done`` (set of keys), ``store.append(row)``
    (skips a key already stored; returns whether it wrote), ``store.rows()``.
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.path = self.folder / RESULTS
        self.folder.mkdir(parents=True, exist_ok=True)
        self._repair()
        self.done = {r["key"] for r in read_rows(self.path)}

    def _repair(self) -> None:
        """Cut a partial last line (a killed write) off the file."""
        if not self.path.is_file():
            return
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return
        cut = data.rfind(b"\n") + 1
        with open(self.path, "r+b") as f:
            f.truncate(cut)
            f.flush()
            os.fsync(f.fileno())

    def append(self, row: dict) -> bool:
        key = row.get("key")
        if not key:
            raise ValueError("a results row needs its unit 'key'")
        if key in self.done:
            return False
        line = (json.dumps(jsonable(row), sort_keys=True, separators=(",", ":"),
                           allow_nan=False) + "\n").encode()
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as e:
            raise write_error(self.path, e) from e
        start = -1
        try:
            start = os.fstat(fd).st_size
            _write_all(fd, line)
            os.fsync(fd)
        except OSError as e:
            if start >= 0:
                with contextlib.suppress(OSError):
                    os.ftruncate(fd, start)  # no partial row left behind
            raise write_error(self.path, e) from e
        finally:
            os.close(fd)
        self.done.add(key)
        return True

    def rows(self) -> list[dict]:
        return read_rows(self.path)

    def drop(self, keys) -> int:
        """Remove the rows of ``keys`` (so that they run again), rewriting the file whole and
        renaming it into place: a crash leaves the old file or the new one, never half of
        either. Returns how many rows went."""
        from mjembodied.io import write_atomic
        keys = set(keys) & self.done
        if not keys:
            return 0
        keep = [line for line in self.path.read_bytes().splitlines(keepends=True)
                if line.strip() and json.loads(line).get("key") not in keys]
        with writing(self.path):
            write_atomic(self.path, lambda tmp: Path(tmp).write_bytes(b"".join(keep)))
        self.done -= keys
        return len(keys)

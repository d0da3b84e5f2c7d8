"""File I/O shared by the whole project: atomic writes, JSON results, path checks.

Standard library only, so importing it pulls in neither mujoco, torch nor numpy.

- :func:`write_atomic` / :func:`write_json`: a reader never sees a half-written file.
- :func:`inside`: resolve a relative path under a root folder, refusing ``..`` escapes and
  symlinks that leave it (scene, house and attack folders).
- :func:`check_output_dir` / :func:`check_output_file`: refuse an output path that cannot
  be written (a file where a folder is wanted, a parent that cannot be created, no
  permission) *before* any work runs; they create nothing.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)


class OutputPathError(ValueError):
    """An output path that cannot be written; the message says why and what to give."""


def write_atomic(path, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``: no half-written file is ever seen.

    The parent folder is created if missing; the temporary file lives beside ``path`` (same
    file system, so the rename is atomic) and is removed if ``write`` raises.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path, obj, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON (``indent`` spaces, trailing newline) atomically; returns the path."""
    path = Path(path)
    text = json.dumps(obj, indent=indent) + "\n"
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path


def inside(root, rel, what: str = "folder") -> Path:
    """``root / rel`` resolved, refusing any path that leaves ``root`` (``..``, absolute
    paths, symlinks pointing out) with a ``ValueError`` that calls ``root`` the ``what``
    (e.g. ``"scene folder"``)."""
    root = Path(root).resolve()
    target = (root / rel).resolve()
    if target != root and root not in target.parents:
        raise ValueError(f"path {str(rel)!r} points outside the {what} {root}; "
                         f"its files must live inside the {what}")
    return target


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink():
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe_writable(folder: Path, what: str, option: str, path: Path) -> None:
    """Create and remove a temporary folder in ``folder``: the only check that also holds for
    read-only mounts and for root (``os.access`` says yes to root everywhere)."""
    try:
        os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".mjembodied-write-check-"))
    except OSError as e:
        raise OutputPathError(
            f"{option} {str(path)!r}: cannot create {what} in {str(folder)!r} "
            f"({e.strerror or e}); choose a folder you can write to") from None


def _check_folder(folder: Path, option: str, path: Path) -> None:
    """``folder`` exists and is writable, or can be created under its nearest existing parent."""
    if folder.exists() or folder.is_symlink():
        if not folder.is_dir():
            raise OutputPathError(f"{option} {str(path)!r} cannot be created: {str(folder)!r} is "
                                  "a file, not a folder; give a path under a folder")
        _probe_writable(folder, "files", option, path)
        return
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise OutputPathError(f"{option} {str(path)!r} cannot be created: {str(existing)!r} is "
                              "a file, not a folder; give a path under a folder")
    _probe_writable(existing, "folders", option, path)


def check_output_dir(path, option: str = "--out") -> Path:
    """Refuse ``path`` as an output folder unless it is a writable folder or can be created
    as one. Creates nothing; returns ``Path(path)``. ``option`` names the setting in the
    message (e.g. ``"--out"``); raises :class:`OutputPathError`."""
    path = Path(path).expanduser()
    if (path.exists() or path.is_symlink()) and not path.is_dir():
        raise OutputPathError(f"{option} {str(path)!r} is a file, not a folder; give a "
                              "folder path (it is created if missing)")
    _check_folder(path.absolute(), option, path)
    return path


def check_output_file(path, option: str = "--out") -> Path:
    """Refuse ``path`` as an output file unless it can be written: not an existing folder,
    and its folder is writable or can be created. Creates nothing; returns ``Path(path)``;
    raises :class:`OutputPathError`."""
    path = Path(path).expanduser()
    if path.is_dir():
        raise OutputPathError(f"{option} {str(path)!r} is a folder; give a file path "
                              "(e.g. out/house.png)")
    _check_folder(path.absolute().parent, option, path)
    return path

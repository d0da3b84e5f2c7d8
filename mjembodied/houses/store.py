"""Shipped houses (``scenes_mjcf/<name>/``) and the on-demand cache for other seeds."""

from __future__ import annotations

import os
from pathlib import Path

from .options import HouseOptions
from .validate import HouseInfo, validate

TRAIN_SEEDS = range(0, 10000)
EVAL_SEEDS = range(10000, 2 ** 31)
# name -> (seed, options) of the houses shipped in scenes_mjcf/ (evaluation seeds only)
SHIPPED = {"eval_10000": (10000, {"n_rooms": 3}), "eval_10001": (10001, {"n_rooms": 4}),
           "eval_10002": (10002, {"n_rooms": 5}), "eval_10003": (10003, {"n_rooms": 6}),
           "eval_10004": (10004, {"n_rooms": 8})}


def _scenes_root() -> Path:
    try:
        from mjembodied import scenes_mjcf
        return Path(scenes_mjcf.__file__).parent
    except ImportError:  # running from a source checkout without installation
        return Path(__file__).resolve().parents[2] / "scenes_mjcf"


def shipped() -> list[str]:
    """Names of the houses shipped in ``scenes_mjcf/`` (sorted)."""
    from ..env.house import shipped_houses
    return shipped_houses()


def build_shipped(root=None) -> list[Path]:
    """(Re)generate every house of ``SHIPPED`` into ``root`` (default: ``scenes_mjcf/``)."""
    from .house import generate
    root = Path(root) if root is not None else _scenes_root()
    return [generate(seed, **opts).save(root / name) for name, (seed, opts) in SHIPPED.items()]


def cache_root() -> Path:
    """``$MJEMBODIED_CACHE/houses`` or ``~/.cache/mjembodied/houses``."""
    base = os.environ.get("MJEMBODIED_CACHE")
    return (Path(base) if base else Path.home() / ".cache" / "mjembodied") / "houses"


def cached(seed: int, **options) -> Path:
    """Folder of the house for ``seed`` and ``options``, generated and saved on first use.

    The folder is ``cache_root()/<seed>-<options digest>-g<generator version>``; it is
    written atomically, so a half-built house is never seen.
    """
    from .house import GENERATOR_VERSION, generate
    opt = HouseOptions.make(**options)
    folder = cache_root() / f"{int(seed)}-{opt.digest()}-g{GENERATOR_VERSION}"
    if (folder / "house.json").is_file() and (folder / "house.xml").is_file():
        return folder
    house = generate(int(seed), options=opt)
    try:
        house.save(folder)
    except OSError:
        if not (folder / "house.json").is_file():  # lost a race only if the winner finished
            raise
    return folder


def path(house, **options) -> Path:
    """Folder of ``house``: a shipped name, a house folder path (or its house.xml), or a seed
    (int; generated with ``options`` and cached) — the one resolver,
    :func:`mjembodied.env.house.resolve_house`."""
    from ..env.house import resolve_house
    return resolve_house(house, **options)


def load(house, **options) -> HouseInfo:
    """Validated :class:`HouseInfo` for a shipped name, a folder, or an int seed."""
    return validate(path(house, **options))

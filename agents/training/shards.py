"""Per-house shards of simulator data, generated in parallel worker processes.

Each house's data (oracle / DAgger episodes or target views) is generated once, with its own
generator ``numpy.random.default_rng([*stream, house_seed])``, and cached as
``<folder>/<house>.pt`` (an :class:`EpisodeSet` of encoder features) beside
``<house>.frames`` (the raw uint8 frames, to encode for an encoder trained later). So a run
over more houses re-uses every finished house, a killed run loses only the houses in
progress, and the result does not depend on the number of workers.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .data import EpisodeSet, FeatureCache, concat, encode_frame_file


def shard_path(folder, seed: int) -> Path:
    return Path(folder) / f"{int(seed)}.pt"


def _make_shard(job: dict) -> str:
    """Worker: generate one house's shard (``job`` as built by :func:`build_shards`)."""
    import torch

    from . import simdata
    torch.set_num_threads(1)
    house = simdata.house_folders([job["seed"]])[0]  # generated here if not yet in the store
    out = Path(job["out"])
    tmp_frames = out.with_suffix(f".frames.tmp{os.getpid()}")
    cache = FeatureCache({}, frame_file=tmp_frames)  # frames only; features come later
    rng = np.random.default_rng(job["stream"])
    fn = getattr(simdata, job["fn"])
    episodes = fn(job["task"], [house], cache, rng, log=lambda *a: None, **job["kwargs"])
    os.replace(tmp_frames, out.with_suffix(".frames"))
    EpisodeSet(cache.tensors(), episodes).save(out)  # the .pt last: it marks the shard done
    return str(out)


def _encode_shard(job: dict) -> str:
    """Worker: add ``kind`` features, encoded from its frames, to one shard."""
    import torch
    torch.set_num_threads(1)
    data = EpisodeSet.load(job["path"])
    if len(data):
        data.feats[job["kind"]] = encode_frame_file(Path(job["path"]).with_suffix(".frames"), job["kind"], job["state"])
    else:
        data.feats[job["kind"]] = torch.zeros(0)
    data.save(job["path"])
    return job["path"]


def _run(worker, jobs, workers: int, desc: str) -> None:
    """``worker(job)`` for every job, in ``workers`` spawned processes (in-process for one)."""
    bar = tqdm(total=len(jobs), desc=desc, unit="house", leave=False)
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            worker(job)
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(worker, job) for job in jobs]):
                fut.result()
                bar.update()
    bar.close()


def build_shards(fn: str, task: str, seeds, folder, stream, kwargs: dict, workers: int = 1,
                 desc: str = "") -> list[Path]:
    """Shard paths of ``simdata.<fn>(task, [house], cache, rng, **kwargs)`` for the house of
    every seed, generating the missing ones with ``workers`` processes (frames only: features
    are added by :func:`load_shards`). ``stream``: the seed prefix of each house's generator
    (the house seed is appended)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [shard_path(folder, s) for s in seeds]
    jobs = [{"fn": fn, "task": task, "seed": int(s), "out": str(p), "kwargs": kwargs, "stream": [*stream, int(s)]}
            for s, p in zip(seeds, paths) if not p.is_file()]
    _run(_make_shard, jobs, workers, desc or f"{fn} {task}")
    return paths


def load_shards(paths, kind: str, encoder_state: dict, workers: int = 1) -> EpisodeSet:
    """The shards' episodes over concatenated ``kind`` features; shards without ``kind``
    features get them from their frames first (``workers`` processes; re-saved with them)."""
    missing = [{"path": str(p), "kind": kind, "state": encoder_state}
               for p in paths if kind not in EpisodeSet.load(p).feats]
    _run(_encode_shard, missing, workers, f"encode {kind}")
    sets = []
    for path in paths:
        data = EpisodeSet.load(path)
        sets.append(EpisodeSet({kind: data.feats[kind]}, data.episodes))
    return concat(sets)

"""Per-house shards of simulator data, generated in parallel worker processes.

Each house's data (oracle / DAgger episodes or target views) is generated once, with its own
generator ``numpy.random.default_rng([*stream, house_seed])``, and cached as
``<folder>/<house>.pt`` (an :class:`EpisodeSet`: the episodes, no features) beside
``<house>.frames`` (the raw uint8 frames) and one ``<house>.<encoder>-<weights>.feats`` per
encoder that has encoded them. So a run over more houses re-uses every finished house, a killed run
loses only the houses in progress, and the result does not depend on the number of workers. The
workers are the benchmark's (:mod:`mjembodied.bench.executor`): a worker process that dies is
replaced and its house generated again. ``executor="ray"`` (``mjembodied train --executor ray``)
runs the same jobs as Ray tasks, on a local instance or the cluster at ``address``: the workers
write their files into the folder directly (jobs carry absolute paths), so on a cluster every
node must see it at the same path (a shared filesystem); the shards are the same either way.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mjembodied.io import write_atomic

from ..checkpoint import weights_digest
from .data import EpisodeSet, FeatureCache, concat, encode_frame_file, feature_kind


def settings_digest(fn: str, task: str, stream, kwargs: dict, version: int = 1) -> str:
    plain = {k: v for k, v in kwargs.items() if k not in ("prior", "policy")}
    blob = json.dumps([fn, task, list(stream), plain] + ([version] if version != 1 else []), sort_keys=True,
                      default=list)
    return hashlib.sha256(blob.encode()).hexdigest()[:8]


def shard_path(folder, seed: int) -> Path:
    return Path(folder) / f"{int(seed)}.pt"


def _make_shard(job: dict) -> str:
    """Worker: generate one house's shard (``job`` as built by :func:`build_shards`)."""
    from . import simdata
    out = Path(job["out"])
    if out.is_file():  # another run finished it meanwhile
        return str(out)
    torch.set_num_threads(1)
    house = simdata.house_folders([job["seed"]])[0]  # generated here if not yet in the store
    tmp_frames = out.with_suffix(f".frames.tmp{os.getpid()}")
    cache = FeatureCache({}, frame_file=tmp_frames)  # keeps the frames only; features come later
    rng = np.random.default_rng(job["stream"])
    fn = getattr(simdata, job["fn"])
    episodes = fn(job["task"], [house], cache, rng, log=lambda *a: None, **job["kwargs"])
    os.replace(tmp_frames, out.with_suffix(".frames"))
    policy = job["kwargs"].get("policy")
    if policy is not None and episodes:  # DAgger: keep the features the policy computed
        _save_policy_features(out, policy, cache.given)
    EpisodeSet(cache.tensors(), episodes).save(out)  # the .pt last: it marks the shard done
    return str(out)


def _save_policy_features(out: Path, policy, given: list) -> None:
    """A DAgger shard's features, as its policy's frozen encoder computed them while acting
    (one frame at a time), saved where :func:`load_shards` looks for that encoder's: no
    second encoding pass. Equal to re-encoding the frames in batches but for float16
    rounding of a few values (checked in the tests)."""
    feats = torch.cat(given)
    path = feature_path(out, feature_kind(policy), tag=weights_digest(policy.encoder.state_dict())[:8])
    write_atomic(path, lambda tmp: torch.save(feats, tmp))


def feature_path(path, kind: str, last: int | None = None, tag: str = "", first: bool = False) -> Path:
    """Where a shard's ``kind`` features live: ``<house>.<kind>-<tag>.feats`` beside it, with
    ``tag`` naming the encoder's weights (one file per encoder, so runs encoding with
    different encoders never overwrite or re-use each other's features);
    ``<house>.<kind>-<tag>.last<N>.feats`` for the last ``N`` frames of each episode only
    (``.first+last<N>`` with its first frame too)."""
    tail = (".first+" if first else ".") + f"last{last}" if last else ""
    tag = f"-{tag}" if tag else ""
    return Path(path).with_suffix(f".{kind.replace('/', '+')}{tag}{tail}.feats")


def _last_rows(episodes, last: int | None, first: bool = False):
    """Frame rows to encode (all, or each episode's last ``last``, after its first frame with
    ``first``) and the episodes re-indexed onto those rows."""
    if not last:
        return None, episodes
    rows, out = [], []
    for ep in episodes:
        every = list(range(ep["start"], ep["start"] + ep["length"]))
        keep = every if len(every) <= last + first else every[:1] * first + every[-last:]
        at = [r - ep["start"] for r in keep]  # positions in the episode: per-frame fields follow
        labels = ep.get("labels", ep["actions"])
        cut = dict(ep, start=len(rows), length=len(keep), actions=[ep["actions"][i] for i in at],
                   labels=[labels[i] for i in at])
        if "target_cells" in ep:
            cut["target_cells"] = [ep["target_cells"][i] for i in at]
        out.append(cut)
        rows += keep
    return rows, out


def _encode_shard(job: dict) -> str:
    """Worker: encode one shard's frames with ``kind`` → its feature file."""
    torch.set_num_threads(1)
    path = Path(job["path"])
    out = feature_path(path, job["kind"], job["last"], job["tag"], job["first"])
    if out.is_file():  # another run finished it meanwhile
        return str(out)
    episodes = EpisodeSet.load(path).episodes
    if episodes:
        rows, _ = _last_rows(episodes, job["last"], job["first"])
        feats = encode_frame_file(path.with_suffix(".frames"), job["kind"], job["state"], rows=rows)
    else:
        feats = torch.zeros(0)
    write_atomic(out, lambda tmp: torch.save(feats, tmp))
    return str(out)


def _run(worker, jobs, workers: int, desc: str, executor: str = "local",
         address: str | None = None) -> None:
    """``worker(job)`` for every job on the benchmark's execution layer
    (:func:`mjembodied.bench.executor.make_executor`). ``executor="local"``
    (:class:`~mjembodied.bench.executor.LocalExecutor`): in this process for one worker or one
    job, else ``workers`` spawned single-threaded processes. ``"ray"``: one single-CPU Ray task
    a job, on the Ray this process already runs, else the cluster at ``address``, else a local
    instance with ``workers`` CPUs (started and shut down here). A worker process that dies
    (SIGKILL, the OOM killer) is replaced and its house done again (a shard's files are written
    under temporary names, its ``.pt`` last), at most ``executor.RETRIES`` more times; a job's
    own exception ends the run."""
    if not jobs:
        return
    from mjembodied.bench.executor import make_executor
    pool = make_executor(executor, max(1, min(int(workers), len(jobs))), 1, address=address)
    bar = tqdm(total=len(jobs), desc=desc, unit="house", leave=False)
    try:
        for _ in pool.imap(worker, jobs):
            bar.update()
    finally:
        pool.close()
        bar.close()


def build_shards(fn: str, task: str, seeds, folder, stream, kwargs: dict, workers: int = 1,
                 desc: str = "", version: int = 1, executor: str = "local",
                 address: str | None = None) -> list[Path]:
    """Shard paths of ``simdata.<fn>(task, [house], cache, rng, **kwargs)`` for the house of
    every seed, generating the missing ones with ``workers`` processes (frames only: features
    are added by :func:`load_shards`). ``stream``: the seed prefix of each house's generator
    (the house seed is appended). The folder name gets a digest of ``stream`` and the plain
    ``kwargs`` (not ``prior`` / ``policy``: the caller names those), so shards made with other
    settings are never mixed in; ``version`` (in the digest) marks a change of what
    ``simdata.<fn>`` records. ``executor`` / ``address``: where the workers run (:func:`_run`)."""
    folder = Path(folder)
    folder = folder.with_name(f"{folder.name}-{settings_digest(fn, task, stream, kwargs, version)}")
    folder.mkdir(parents=True, exist_ok=True)
    paths = [shard_path(folder, s) for s in seeds]
    jobs = [{"fn": fn, "task": task, "seed": int(s), "out": str(p.absolute()), "kwargs": kwargs,
             "stream": [*stream, int(s)]}
            for s, p in zip(seeds, paths) if not p.is_file()]
    _run(_make_shard, jobs, workers, desc or f"{fn} {task}", executor, address)
    return paths


def load_shards(paths, kind: str, encoder_state: dict, workers: int = 1, last: int | None = None,
                first: bool = False, executor: str = "local", address: str | None = None) -> EpisodeSet:
    """The shards' episodes over concatenated ``kind`` features; shards without ``kind``
    features get them from their frames first (``workers`` processes). ``last=N``: only each
    episode's last N frames (what the answerers read; ``first``: and its first frame), its
    episodes cut to those frames.
    Feature files are named after a digest of ``encoder_state``. ``executor`` / ``address``:
    where the workers run (:func:`_run`)."""
    tag = weights_digest(encoder_state)[:8]
    missing = [{"path": str(Path(p).absolute()), "kind": kind, "state": encoder_state, "last": last, "tag": tag, "first": first}
               for p in paths if not feature_path(p, kind, last, tag, first).is_file()]
    _run(_encode_shard, missing, workers, f"encode {kind}", executor, address)
    return concat([EpisodeSet({kind: torch.load(feature_path(p, kind, last, tag, first), map_location="cpu",
                                                weights_only=True)},
                              _last_rows(EpisodeSet.load(p).episodes, last, first)[1]) for p in paths])

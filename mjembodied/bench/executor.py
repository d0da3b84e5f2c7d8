"""Executors: where the units run. The interface is one method,

``executor.imap(fn, specs) -> iterator of (spec, row)`` — ``fn(spec_json) -> row`` applied
to every spec (JSON dicts, so they pickle and travel anywhere), yielded as they finish (any
order). ``close()`` stops outstanding work (a stopped unit simply stays undone).

- :class:`LocalExecutor` ``(workers=1)``: in this process, one unit after another;
  ``workers > 1``: a process pool (``spawn`` start method — safe with GL contexts and torch
  — each worker single-threaded, ``threads`` torch / OpenMP threads).

A distributed executor (issue 23: Ray) implements the same ``imap`` / ``close``; the unit
function and its spec need nothing from the calling process.
"""

from __future__ import annotations

import os


def _init_worker(threads: int) -> None:
    import mjembodied  # noqa: F401  (selects the headless GL backend before mujoco loads)
    import torch
    torch.set_num_threads(int(threads))


class LocalExecutor:
    """Sequential (``workers=1``) or a local process pool (``workers > 1``)."""

    def __init__(self, workers: int = 1, threads: int = 1):
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self.threads = int(threads)
        self._pool = None

    def imap(self, fn, specs):
        specs = list(specs)
        if self.workers == 1 or len(specs) <= 1:
            _init_worker(self.threads)
            for spec in specs:
                yield spec, fn(spec)
            return
        import concurrent.futures as cf
        import multiprocessing as mp
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # read by the workers at import
            os.environ.setdefault(var, str(self.threads))
        self._pool = cf.ProcessPoolExecutor(max_workers=min(self.workers, len(specs)),
                                            mp_context=mp.get_context("spawn"),
                                            initializer=_init_worker, initargs=(self.threads,))
        try:
            futures = {self._pool.submit(fn, spec): spec for spec in specs}
            for fut in cf.as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            self.close()

    def close(self) -> None:
        if self._pool is not None:
            procs = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:  # a unit cut off here is simply not done: it reruns on resume
                if p.is_alive():
                    p.terminate()
            self._pool = None


def make_executor(name: str = "local", workers: int = 1, threads: int = 1):
    """An executor by name (``local``; issue 23 adds ``ray``)."""
    if name == "local":
        return LocalExecutor(workers=workers, threads=threads)
    raise ValueError(f"unknown executor {name!r}; executors: local")

"""Executors: where the units run. The interface is one method,

``executor.imap(fn, specs) -> iterator of (spec, row)`` — ``fn(spec_json) -> row`` applied
to every spec (JSON dicts, so they pickle and travel anywhere), yielded as they finish (any
order). ``close()`` stops outstanding work (a stopped unit simply stays undone); ``workers``
is how many units run at once. Workers never write results: the caller stores each row
after ``imap`` yields it, so a unit cut off mid-way leaves nothing behind.

- :class:`LocalExecutor` ``(workers=1)``: in this process, one unit after another;
  ``workers > 1``: a process pool (``spawn`` start method — safe with GL contexts and torch
  — each worker single-threaded, ``threads`` torch / OpenMP threads). A worker that dies
  mid-unit (SIGKILL, the OOM killer, a segfault) breaks the pool: the pool is rebuilt and
  the units that were running are submitted again, each at most ``retries`` more times.
  Workers ignore SIGINT, so Ctrl-C reaches the parent alone, which terminates them.
- :class:`~.ray_executor.RayExecutor` (``make_executor("ray")``; ``pip install -e
  ".[ray]"``): the same units as Ray tasks on a local instance or a cluster.

A unit whose worker died ``retries + 1`` times is given up; the other units still run, then
``imap`` raises :class:`WorkerLostError` naming the lost units (nothing is stored for them:
a resumed run tries them again).
"""

from __future__ import annotations

import collections
import os
import signal

EXECUTORS = ("local", "ray")
RETRIES = 2  # more tries of a unit whose worker process died


class ExecutorError(ValueError):
    """An executor that cannot run as asked; the message says what to do."""


class WorkerLostError(ExecutorError):
    """Units whose worker process died on every try (``lost``: their specs)."""

    def __init__(self, message: str, lost: list):
        super().__init__(message)
        self.lost = lost


def describe(spec) -> str:
    """A unit spec in words (label, house, seed, spawn, key); any other spec as its repr."""
    try:
        from .spec import UnitSpec
        u = UnitSpec.from_json(spec)
        return f"{u.label()} ({u.task}, house {u.house}, seed {u.seed}, T-{u.spawn}; key {u.key})"
    except Exception:  # noqa: BLE001 - not a unit spec: show it as it is
        text = repr(spec)
        return text if len(text) <= 100 else text[:97] + "..."


def lost_error(lost: list, tries: int, where: str, done: int) -> WorkerLostError:
    """The :class:`WorkerLostError` for ``lost`` [(spec, cause)] after ``tries`` tries each."""
    lines = [f"  {describe(spec)}: {cause}" for spec, cause in lost]
    return WorkerLostError(
        f"{len(lost)} unit(s) lost: the {where} running them died on each of {tries} tries "
        f"(out of memory? look for 'Killed process' in dmesg); {done} other unit(s) finished "
        "and were stored. Run the same command again to retry the lost units (nothing was "
        "stored for them), with fewer workers if memory is short:\n" + "\n".join(lines),
        [spec for spec, _ in lost])


def _init_worker(threads: int) -> None:
    import mjembodied  # noqa: F401  (selects the headless GL backend before mujoco loads)
    import torch
    torch.set_num_threads(int(threads))


_started = None  # in a pool worker: the queue it reports (unit index, pid) to


def _init_pool_worker(threads: int, started) -> None:
    global _started
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it ends the pool
    _started = started
    _init_worker(threads)


def _run_reported(fn, index: int, spec):
    """In a pool worker: say which unit this process runs (so a death is blamed on the unit
    that caused it), then run it."""
    _started.put((index, os.getpid()))
    return fn(spec)


def exit_detail(code) -> str:
    """``-9`` → ``"worker died (SIGKILL)"``; None → ``"worker died"``."""
    if code is None:
        return "worker died"
    try:
        return f"worker died ({signal.Signals(-code).name if code < 0 else f'exit code {code}'})"
    except ValueError:
        return f"worker died (exit code {code})"


class LocalExecutor:
    """Sequential (``workers=1``) or a local process pool (``workers > 1``) that rebuilds
    itself when a worker dies and submits the units that were running again; the unit whose
    worker died counts a try (at most ``retries`` more), the others ran beside it and
    simply start over. ``keep_open=True`` keeps one pool (and what its workers cached) for
    every ``imap`` call until :meth:`close` — for callers that map a batch at a time.
    ``isolate=True`` runs even one worker in a child process, so that a native crash of a
    unit (MuJoCo, GL, torch) is retried like a worker death instead of ending the run —
    what ``mjembodied benchmark`` uses (one such crash, "free(): corrupted unsorted
    chunks", ended an in-process run after 9 units here)."""

    def __init__(self, workers: int = 1, threads: int = 1, retries: int = RETRIES,
                 keep_open: bool = False, isolate: bool = False):
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if int(retries) < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.workers = int(workers)
        self.threads = int(threads)
        self.retries = int(retries)
        self.keep_open = bool(keep_open)  # one pool for every imap call until close()
        self.isolate = bool(isolate)      # child processes even for one worker
        self._pool = self._started = None

    def imap(self, fn, specs):
        specs = list(specs)
        if not self.isolate and (self.workers == 1 or len(specs) <= 1):
            _init_worker(self.threads)
            for spec in specs:
                yield spec, fn(spec)
            return
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # read by the workers at import
            os.environ.setdefault(var, str(self.threads))
        queue = collections.deque(enumerate(specs))
        tries = collections.Counter()
        running, lost, done = {}, [], 0
        try:
            while queue or running:
                if self._pool is None:
                    self._open(self.workers if self.keep_open else min(self.workers, len(queue)))
                while queue and len(running) < self.workers:  # no backlog: a break hits these only
                    i, spec = queue.popleft()
                    running[self._pool.submit(_run_reported, fn, i, spec)] = (i, spec)
                finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                blamed = {}
                if any(isinstance(f.exception(), BrokenProcessPool) for f in finished):
                    blamed = self._blame()
                    finished, _ = cf.wait(running)  # the broken pool fails all the others now
                    self.close()
                retry = []
                for fut in finished:
                    i, spec = running.pop(fut)
                    if not isinstance(fut.exception(), BrokenProcessPool):
                        done += 1
                        yield spec, fut.result()  # a unit's own exception (a bug) ends the run
                        continue
                    if not blamed or i in blamed:  # unknown: every unit running counts it
                        tries[i] += 1
                    if tries[i] > self.retries:
                        lost.append((spec, exit_detail(blamed.get(i))))
                    else:
                        retry.append((i, spec))
                queue.extendleft(reversed(sorted(retry)))
        finally:
            if not self.keep_open or lost:
                self.close()
        if lost:
            raise lost_error(lost, self.retries + 1, "worker process", done)

    def _open(self, workers: int) -> None:
        import concurrent.futures as cf
        import multiprocessing as mp
        ctx = mp.get_context("spawn")
        self._started = ctx.SimpleQueue()
        self._pool = cf.ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx,
                                            initializer=_init_pool_worker,
                                            initargs=(self.threads, self._started))

    def _blame(self) -> dict:
        """{unit index: exit code} of the units whose worker died by itself (not by the
        SIGTERM with which the broken pool ends the others)."""
        procs = dict(getattr(self._pool, "_processes", None) or {})
        manager = getattr(self._pool, "_executor_manager_thread", None)
        if manager is not None:  # it ends the others and reaps every worker, then stops:
            manager.join(timeout=30.0)  # reaping here too would race it for the exit codes
        unit_of = {}
        while not self._started.empty():
            i, pid = self._started.get()
            unit_of[pid] = i
        return {unit_of[pid]: p.exitcode for pid, p in procs.items()
                if pid in unit_of and p.exitcode not in (None, 0, -signal.SIGTERM)}

    def close(self) -> None:
        if self._pool is not None:
            procs = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:  # a unit cut off here is simply not done: it reruns on resume
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(timeout=5.0)
            self._pool = None
        if self._started is not None:
            self._started.close()
            self._started = None


def make_executor(name: str = "local", workers: int = 1, threads: int = 1,
                  address: str | None = None, retries: int = RETRIES, isolate: bool = False):
    """An executor by name: ``local`` (``workers`` processes; ``isolate`` even for one, see
    :class:`LocalExecutor`) or ``ray`` (Ray tasks on the cluster at ``address``, else on a
    local instance with ``workers`` CPUs; always in worker processes)."""
    if name == "local":
        if address is not None:
            raise ExecutorError("a Ray address is for the ray executor: add --executor ray, "
                                "or leave --ray-address out")
        return LocalExecutor(workers=workers, threads=threads, retries=retries, isolate=isolate)
    if name == "ray":
        from .ray_executor import RayExecutor
        return RayExecutor(address=address, workers=None if address else workers,
                           threads=threads, retries=retries)
    from mjembodied.errors import did_you_mean
    hint = did_you_mean(str(name), list(EXECUTORS))
    raise ExecutorError(f"unknown executor {name!r}{'; ' + hint if hint else ''} "
                        f"(executors: {', '.join(EXECUTORS)})")

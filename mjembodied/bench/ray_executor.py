"""The Ray executor: benchmark units as Ray tasks, on a local instance or a cluster.

``RayExecutor(address=None, workers=None, threads=1, retries=2)`` has the interface of
:mod:`.executor` (``imap(fn, specs) -> (spec, row)``, ``close()``, ``workers``): each spec
is one task ``fn(spec)`` that reserves ``threads`` CPUs (1 by default) and is retried up to
``retries`` times when its worker process or node dies (``max_retries``; a unit's own
failure is its row, never retried). The caller stores the rows — results stream into
``results.jsonl`` exactly as with the local executor — and a unit whose worker died on every
try is given up (:class:`~.executor.WorkerLostError` once the others have finished).

``address``: a running cluster (``HOST:PORT`` as printed by ``ray start --head``, ``auto``,
or ``ray://HOST:PORT``); every node needs this project installed (``pip install -e
".[ray]"``) and the houses the units name. None: a local instance with ``workers`` CPUs
(all of them when None; its workers at the caller's priority, not Ray's default nice 15,
unless ``RAY_worker_niceness`` is set), shut down again by :meth:`close`. A Ray already
initialised in this process (``ray.init`` by the caller) is used as it is and left running.

Ray is optional: it is imported when an executor is made, and a missing Ray is an
:class:`~.executor.ExecutorError` naming the install command.
"""

from __future__ import annotations

import collections
import os
import socket

from .executor import RETRIES, ExecutorError, _init_worker, lost_error

INSTALL = 'pip install -e ".[ray]"'


def import_ray():
    """The ``ray`` module, or an ExecutorError that names the install command."""
    try:
        import ray
    except ImportError as e:
        raise ExecutorError(f"--executor ray needs Ray, which is not installed here ({e}); "
                            f"install it with {INSTALL} (or pip install ray==2.61.0)") from None
    return ray


def run_task(fn, spec, threads: int):
    """One unit in a Ray worker process: headless GL and ``threads`` torch threads first."""
    _init_worker(threads)
    return fn(spec)


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a ``HOST:PORT`` that nothing answers (Ray itself waits minutes)."""
    host, sep, port = address.rpartition(":")
    if "://" in address or not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout).close()
    except OSError as e:
        raise ExecutorError(f"--ray-address {address}: nothing answers there ({e.strerror or e}); "
                            "start a head node with 'ray start --head' and give the address it "
                            "prints, or leave --ray-address out for a local Ray instance") from None


class RayExecutor:
    """Units as Ray tasks (see the module docstring)."""

    def __init__(self, address: str | None = None, workers: int | None = None,
                 threads: int = 1, retries: int = RETRIES, window: int | None = None):
        if int(threads) < 1 or int(retries) < 0 or (workers is not None and int(workers) < 1):
            raise ValueError(f"need workers >= 1, threads >= 1, retries >= 0; got "
                             f"{workers}, {threads}, {retries}")
        ray = import_ray()
        self._ray = ray
        self.threads, self.retries = int(threads), int(retries)
        self._owns, self._pending = False, {}
        if address:
            _check_reachable(address)
        if not ray.is_initialized():
            if address:
                ray.init(address=address, include_dashboard=False)
            else:
                cpus = None if workers is None else int(workers) * self.threads
                # Ray runs its workers at nice 15 by default: beside any other job they would
                # get the leftovers, while the local executor's workers run at the caller's
                # priority. The same priority for both, unless the caller set it.
                os.environ.setdefault("RAY_worker_niceness", "0")
                ray.init(num_cpus=cpus, include_dashboard=False)
            self._owns = True
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < self.threads:
            self.close()
            raise ExecutorError(f"the Ray cluster has {cpus} CPU(s) but each unit asks for "
                                f"--threads {self.threads}; give fewer threads")
        self.workers = cpus // self.threads
        self.window = int(window) if window else 2 * self.workers  # tasks queued at once
        self._task = ray.remote(run_task).options(num_cpus=self.threads,
                                                  max_retries=self.retries,
                                                  retry_exceptions=False)
        ex = ray.exceptions
        self._lost_errors = (ex.WorkerCrashedError, ex.NodeDiedError, ex.OutOfMemoryError,
                             ex.LocalRayletDiedError, ex.ObjectLostError)

    def imap(self, fn, specs):
        ray = self._ray
        queue = collections.deque(specs)
        lost, done = [], 0
        try:
            while queue or self._pending:
                while queue and len(self._pending) < self.window:
                    spec = queue.popleft()
                    self._pending[self._task.remote(fn, spec, self.threads)] = spec
                ready, _ = ray.wait(list(self._pending), num_returns=1)
                for ref in ready:
                    spec = self._pending.pop(ref)
                    try:
                        row = ray.get(ref)
                    except self._lost_errors as e:
                        lost.append((spec, f"{type(e).__name__}: {str(e).splitlines()[0]}"))
                        continue
                    done += 1
                    yield spec, row
        finally:
            self._cancel()
        if lost:
            raise lost_error(lost, self.retries + 1, "Ray worker", done)

    def _cancel(self) -> None:
        for ref in list(self._pending):
            try:
                self._ray.cancel(ref, force=True)  # kills the worker running it
            except Exception:  # noqa: BLE001 - finished or already gone
                pass
        self._pending.clear()

    def close(self) -> None:
        """Cancel outstanding tasks; shut down the Ray instance if this executor started it."""
        if self._ray.is_initialized():
            self._cancel()
            if self._owns:
                self._ray.shutdown()
        self._owns = False

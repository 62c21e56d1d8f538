"""Where a sweep's runs execute: a local process pool (default, one worker per core) or a Dask
distributed cluster (`--scheduler ADDRESS`). Both take the same task dicts and the same
`worker.run_task`, and yield the result rows as they complete.

Local pool: on Linux the workers are forked from this process once it has run two ticks of a
scenario (so every block's module is loaded and a worker starts in milliseconds, not the 2-4 s of
importing numpy/scipy/python-control), all of them when the pool is made, before any other thread
exists; elsewhere they are spawned. SIGINT
is ignored in the workers (Ctrl-C is the parent's to handle); the FMUs are those in fmus/build/.

Dask: the client reads its built .fmu files (~110 kB) and scatters them once to every worker
(broadcast); each task carries a reference to that data, and the worker unpacks it into a cache
folder named by its hash (worker.materialize_fmus). So the binaries travel with the tasks: workers
need this package installed (same Python environment, as Dask requires anyway; the executor checks
that every worker's sources hash like the client's) but no C compiler, and every worker runs the
same bytes as the client, on the same OS/architecture.
"""

from __future__ import annotations

import os
import signal
import sys
import uuid
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from cosim.errors import CosimError


def _worker_init() -> None:
    from cosim.sweep.worker import limit_blas_threads

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    limit_blas_threads()


def _die_with_parent() -> None:
    """Linux: the worker is killed when the process that made the pool ends (PR_SET_PDEATHSIG).
    Without it a worker whose parent left after Ctrl-C (its pipe's write end still open in the
    worker itself) waited on its task queue for ever, holding the caller's stdout and stderr open."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)   # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:   # the parent already left before the call
        os._exit(1)


class LocalPool:
    """A process pool on this machine; `workers` defaults to the number of cores."""

    def __init__(self, workers: int | None = None):
        from cosim.fmu.build import ensure_fmus

        import cosim.sweep.worker  # noqa: F401 - imported once here, inherited by the forked workers

        self.workers = workers or os.cpu_count() or 1
        self._fmus = {k: str(v) for k, v in ensure_fmus().items()}
        from cosim.run.warm_up import warm_up

        warm_up({k: Path(v) for k, v in self._fmus.items()})   # before the fork: the workers inherit it all
        self._pool = self._make()
        self.description = f"local pool, {self.workers} worker{'s' * (self.workers != 1)}"

    def _make(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        if sys.platform.startswith("linux"):
            ctx = mp.get_context("fork")
        else:  # pragma: no cover - macOS / Windows: fork is unsafe or missing
            ctx = mp.get_context("spawn")
        pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_worker_init)
        # With fork, every worker starts at the first submit: do it now, while this process has
        # only its main thread (no progress-bar or client threads copied into the children).
        pool.submit(int).result()
        return pool

    def map(self, fn: Callable, tasks: Iterable[dict]) -> Iterator[tuple[dict, Any, BaseException | None]]:
        """(task, result, None) or (task, None, exception) per task, as they complete."""
        from concurrent.futures import as_completed

        if getattr(self._pool, "_broken", False):   # a worker died in an earlier map: start afresh
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._make()
        futures = {self._pool.submit(fn, t, self._fmus): t for t in tasks}
        try:
            for fut in as_completed(futures):
                exc = fut.exception()
                yield futures[fut], (None if exc else fut.result()), exc
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """Runs tasks on a Dask distributed cluster reached at `address` (tcp://host:8786, ...)."""

    def __init__(self, address: str, timeout_s: float = 10.0):
        from cosim.fmu.build import ensure_fmus

        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - a dependency of the package
            raise CosimError("--scheduler: needs dask[distributed] (pip install 'dask[distributed]')") from None
        try:
            self.client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            raise CosimError(f"--scheduler {address}: cannot reach the Dask scheduler: {exc}") from None
        self.workers = len(self.client.scheduler_info().get("workers", {}))
        from cosim.sweep.worker import code_hash

        mine = code_hash()
        theirs = self.client.run(code_hash)   # {worker address: hash}
        other = {w: h for w, h in theirs.items() if h != mine}
        if other:
            self.client.close()
            w, h = next(iter(other.items()))
            raise CosimError(f"--scheduler {address}: worker {w} runs other turtle-cosim code (sources "
                             f"{h}, here {mine}); install the same version on every worker")
        blobs = {k: p.read_bytes() for k, p in ensure_fmus().items()}
        # One object scattered to every worker; tasks carry the future, resolved worker-side.
        self._fmus = self.client.scatter([blobs], broadcast=True)[0] if self.workers else None
        if not self.workers:
            self.client.close()
            raise CosimError(f"--scheduler {address}: the cluster has no workers")
        self.description = f"Dask cluster {address}, {self.workers} worker{'s' * (self.workers != 1)}"

    def map(self, fn: Callable, tasks: Iterable[dict]) -> Iterator[tuple[dict, Any, BaseException | None]]:
        from distributed import as_completed

        tag = uuid.uuid4().hex[:8]
        futures = {}
        for t in tasks:
            f = self.client.submit(fn, t, self._fmus, key=f"cosim-run-{t['key']}-{tag}", pure=False)
            futures[f] = t
        try:
            for fut in as_completed(list(futures)):
                try:
                    yield futures[fut], fut.result(), None
                except Exception as exc:  # noqa: BLE001 - a lost worker: the row records it
                    yield futures[fut], None, exc
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self.client.close()


def make_executor(scheduler: str | None, workers: int | None):
    if scheduler:
        if workers:
            raise CosimError("--workers: not with --scheduler (the cluster has its own workers)")
        return DaskExecutor(scheduler)
    if workers is not None and workers < 1:
        raise CosimError(f"--workers: expected an integer >= 1, got {workers}")
    return LocalPool(workers)

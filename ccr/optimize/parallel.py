"""Where the optimize stage's independent work units run: here, in a local process pool, or on a
Dask distributed cluster.

A work unit is a pure function of picklable data (a batch of :class:`~ccr.optimize.paths.FitRequest`
or one robot's profile chain), so it gives the same bytes wherever it runs and the plan does not
depend on ``--jobs`` or ``--scheduler``.  :class:`Workers` hides which engine runs them behind
:meth:`Workers.map`, which returns results in the order of its inputs.

* ``jobs=1`` and no scheduler: everything runs in this process, as before.
* ``jobs=N``: a :class:`concurrent.futures.ProcessPoolExecutor` of ``N`` processes, started on the
  first batch big enough to be worth it (a small recompile pays no start-up).  Its processes
  are forked when this process runs no other thread (nothing to re-import), spawned otherwise
  (forking beside a running thread is unsafe).
* ``scheduler="tcp://host:port"``: the same units go to an existing Dask cluster through
  :meth:`distributed.Client.get_executor`; ``dask[distributed]`` is the optional extra ``ccr[dask]``.
  Its workers must have the same CCR installed; run them with one thread each
  (``dask worker ADDRESS --nthreads 1 --nworkers N``): the fits hold the GIL (and a lock, as
  neither CasADi's work memory nor IPOPT's output redirection is thread-safe), so threads in one
  worker process add nothing.  The pool counts worker processes, not threads, and warns
  (:class:`WorkersWarning`) when a worker runs more than one.
"""

from __future__ import annotations

import concurrent.futures as cf
import gc
import math
import multiprocessing
import os
import threading
import warnings
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, TypeVar

__all__ = ["MIN_PARALLEL", "Workers", "WorkersError", "WorkersWarning", "all_cores"]

Item = TypeVar("Item")
Result = TypeVar("Result")

#: Fewer units than this run in this process: a pool's start-up costs more than they do.
MIN_PARALLEL = 4
#: Batches shrink as the work runs out (guided self-scheduling): each takes this share of what
#: is left per worker, so the first are big (few hand-overs) and the last small (a slow batch at
#: the end keeps one worker busy for a short while only).
GUIDED_SHARE = 1 / 3
#: Seconds to wait for a Dask scheduler to answer before giving up on it; the environment
#: variable ``CCR_SCHEDULER_TIMEOUT`` overrides it (a slow link, or a test that wants no wait).
CONNECT_TIMEOUT = 10.0


class WorkersError(Exception):
    """The work cannot be sent where it was asked to go (Dask missing, scheduler unreachable)."""


class WorkersWarning(UserWarning):
    """The work runs, but not as fast as it could (a Dask worker with several threads)."""


def all_cores() -> int:
    """The number of cores this process may run on (the default of ``--jobs``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


def guided_batches(count: int, jobs: int) -> list[tuple[int, int]]:
    """``(start, end)`` of consecutive batches covering ``count`` items for ``jobs`` workers,
    each :data:`GUIDED_SHARE` of what is left per worker (at least one item)."""
    bounds: list[tuple[int, int]] = []
    start = 0
    while start < count:
        size = max(1, math.ceil((count - start) * GUIDED_SHARE / jobs))
        bounds.append((start, min(count, start + size)))
        start += size
    return bounds


class Workers:
    """Runs batches of independent work units in order-preserving maps.

    Use it as a context manager: leaving it shuts the pool down (or closes the Dask client);
    leaving it by an exception cancels whatever has not started.
    """

    def __init__(self, jobs: int = 1, scheduler: str | None = None) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1, not {jobs}")
        self.jobs = jobs
        self.scheduler = scheduler
        self._pool: cf.Executor | None = None
        self._client: Any = None
        if scheduler is not None:
            self._client = _dask_client(scheduler)
            self._pool = self._client.get_executor()
            threads: dict[str, int] = self._client.nthreads()
            # One fit at a time per worker process, whatever its threads: the batches are cut
            # for the processes that really run in parallel.
            self.jobs = max(1, len(threads))
            crowded = sorted(address for address, n in threads.items() if n > 1)
            if crowded:
                warnings.warn(
                    f"{len(crowded)} of the {len(threads)} Dask workers at {scheduler} run several "
                    f"threads (e.g. {crowded[0]}: {threads[crowded[0]]}); the fits hold the GIL, so "
                    "each worker fits one path at a time: start them with "
                    "`dask worker ADDRESS --nthreads 1 --nworkers N` to use N cores",
                    WorkersWarning,
                    stacklevel=2,
                )

    @property
    def local(self) -> bool:
        """Whether units run on this machine (here or in its processes), so they may write its
        files: the fit cache's entries are then written by the units, in parallel."""
        return self.scheduler is None

    @property
    def parallel(self) -> bool:
        """Whether units may run somewhere else than this process."""
        return self.scheduler is not None or self.jobs > 1

    def map(
        self,
        function: Callable[[Sequence[Item]], list[Result]],
        items: Sequence[Item],
        on_done: Callable[[int], None] | None = None,
    ) -> list[Result]:
        """``function`` applied to batches of ``items``; the results in the order of ``items``.

        ``function`` takes a batch (a list of items) and returns one result per item; it must be
        a module-level function so that it pickles by name.  ``on_done(n)`` is called as each
        batch of ``n`` items is finished (for progress).
        """
        if not items:
            return []
        if not self.parallel or len(items) < MIN_PARALLEL:
            results = function(list(items))
            if on_done is not None:
                on_done(len(items))
            return results
        starting = self._pool is None
        pool = self._executor()
        batches = [list(items[start:end]) for start, end in guided_batches(len(items), self.jobs)]
        if starting and self.scheduler is None:
            # A forked pool's processes start on the first submit. Freezing the collector first
            # keeps what this process holds (the script, the timeline: a big heap) out of the
            # workers' collections: otherwise each full collection there walks all of it and
            # copies every page it touches (the "gc.freeze() before fork" of the gc docs).
            gc.freeze()
            try:
                futures = {pool.submit(function, batches[0]): 0}
            finally:
                gc.unfreeze()
            futures.update({pool.submit(function, batch): n for n, batch in enumerate(batches[1:], 1)})
        else:
            futures = {pool.submit(function, batch): n for n, batch in enumerate(batches)}
        out: list[list[Result] | None] = [None] * len(batches)
        try:
            for future in cf.as_completed(futures):
                n = futures[future]
                out[n] = future.result()
                if on_done is not None:
                    on_done(len(batches[n]))
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        return [r for batch in out if batch is not None for r in batch]

    def _executor(self) -> cf.Executor:
        if self._pool is None:
            # fork is immediate and shares what is already imported; beside other threads it is
            # unsafe, so spawn then (the same rule as the CLI's child process).
            forkable = "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
            context = multiprocessing.get_context("fork" if forkable else "spawn")
            self._pool = cf.ProcessPoolExecutor(max_workers=self.jobs, mp_context=context)
        return self._pool

    def close(self, cancel: bool = False) -> None:
        """Stop the pool (waiting for running units unless ``cancel``) and close the client."""
        if isinstance(self._pool, cf.ProcessPoolExecutor):
            self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
        elif self._pool is not None:
            self._pool.shutdown(wait=not cancel)  # Dask's executor: not waiting cancels the rest
        self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> Workers:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close(cancel=kind is not None)

    def __repr__(self) -> str:
        where = f"scheduler={self.scheduler!r}" if self.scheduler else f"jobs={self.jobs}"
        return f"Workers({where})"


def _dask_client(address: str) -> Any:
    """A Dask client connected to ``address``; :class:`WorkersError` saying what is wrong."""
    try:
        from distributed import Client
    except ImportError:
        raise WorkersError(
            "--scheduler needs Dask's distributed scheduler, which is not installed; "
            "install it with `pip install 'ccr[dask]'` (or `pip install 'dask[distributed]'`)"
        ) from None
    try:
        timeout = float(os.environ.get("CCR_SCHEDULER_TIMEOUT", CONNECT_TIMEOUT))
    except ValueError:
        timeout = CONNECT_TIMEOUT
    try:
        return Client(address, timeout=timeout, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise WorkersError(
            f"cannot reach the Dask scheduler at {address!r} ({type(exc).__name__}: {exc}); "
            "check the address (tcp://HOST:PORT) and that `dask scheduler` runs there"
        ) from None

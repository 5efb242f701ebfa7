"""Local Dask clusters whose workers start warm and run at in-process speed.

``scheduler="local"`` (:mod:`thrustalloc.parallel`) runs chunks of work on a
``dask.distributed.LocalCluster`` of this machine. :func:`start_local_cluster` starts
it the way that measured fastest on 2 cores (``python benchmarks/bench_campaign.py``):

* **Workers forked from a warm forkserver.** Started the default way (``spawn``),
  each worker is a fresh interpreter that imports Dask, numpy and thrustalloc and
  loads numba's compiled kernels before its first chunk: 2-3 s of CPU per worker on
  the very cores that should be working. Here the workers are forked from a
  ``forkserver`` process (started once per Python process, single-threaded) that has
  imported :data:`PRELOAD` first, :mod:`thrustalloc.warm` among them, which loads the
  kernels; where that forkserver already runs without them (it was started by other
  code first), workers still work and load the kernels on first use.
* **Or forked from this process, on request** (Linux, ``THRUSTALLOC_FORK_WORKERS=1``,
  :func:`fork_workers`). A worker then has all this process has loaded, kernels
  included, in a few milliseconds, and a cluster is up in 0.3-0.5 s instead of
  1.5-3 s; :mod:`thrustalloc.forks` makes each fork wait for a moment when no other
  thread is loading a kernel, importing a module or logging. It is not the default:
  a fork copies only the forking thread, and a lock that another thread holds at
  that moment and that nothing releases (a direct write to a stream, a progress bar,
  a user's own thread) leaves the worker waiting for ever.
* **One thread per worker, one BLAS thread.** Every worker is a single-threaded
  process (a chunk is Python and small arrays: threads would only fight over the
  GIL) and runs with ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
  ``MKL_NUM_THREADS`` at 1 (Dask's own default; a forked worker's BLAS, loaded here
  already, is set to one thread by :func:`~thrustalloc.forks.set_blas_threads`), so
  two workers never ask for more than the two cores. numba's threads are not used
  (no kernel is ``parallel``).
* **No statistical profiler, no GIL monitor.** A Dask worker samples the stack of
  every thread every 10 ms for its dashboard, and measures the GIL's contention by
  taking it every millisecond; there is no dashboard here, and both take the GIL that
  the chunk needs. The periodic chores of the scheduler and the workers run less
  often (:data:`CHORES`).
* **Dask's malloc trim threshold unset.** Dask sets ``MALLOC_TRIM_THRESHOLD_`` for its
  workers, which fixes glibc's mmap threshold: every large numpy temporary is then
  mapped and unmapped afresh, which makes array-heavy chunks 2-3x slower than
  in-process.

While the cluster starts (in a background thread, :class:`ClusterStart`), the first
chunks of work run in this process (:func:`run_while_starting`), so that the start-up
takes almost nothing from the time to the answer; a map that ends before the workers
are up has simply run in-process.

Dask is imported only when a cluster is started.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import threading
from collections.abc import Callable, Generator, Iterator
from concurrent.futures import Future, ThreadPoolExecutor, wait
from typing import Any

from thrustalloc.forks import can_fork, safe_forks, set_blas_threads

__all__ = [
    "CHORES",
    "FORK_VARIABLE",
    "PRELOAD",
    "ClusterStart",
    "fork_workers",
    "run_while_starting",
    "start_local_cluster",
]

#: How often the scheduler and each worker run their periodic chores (Dask's defaults:
#: 20 ms, 100 ms, 500 ms): idle, they took 2 % of a core per worker and 4 % in this
#: process (0.6 % and 1.2 % with these), more on a loaded machine.
CHORES = {
    "distributed.admin.tick.interval": "200ms",  # the check that the event loop runs
    "distributed.worker.memory.monitor-interval": "1s",  # memory limits (spill, pause)
    "distributed.admin.system-monitor.interval": "2s",  # the dashboard's CPU/memory log
}

#: Modules the forkserver of local workers imports before it forks the first worker.
PRELOAD = ("distributed", "numpy", "thrustalloc.warm")


#: The environment variable that asks for workers forked from this process.
FORK_VARIABLE = "THRUSTALLOC_FORK_WORKERS"


def fork_workers() -> bool:
    """Whether local workers are forked from this process rather than from a forkserver.

    Only on Linux, and only when :data:`FORK_VARIABLE` is ``1``.

    Examples
    --------
    >>> import os
    >>> fork_workers() == (can_fork() and os.environ.get(FORK_VARIABLE) == "1")
    True
    """
    return can_fork() and os.environ.get(FORK_VARIABLE) == "1"


def _forkserver_preload() -> bool:
    """Use the forkserver with :data:`PRELOAD` (False where there is no forkserver)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    import dask
    from distributed import utils

    # Dask's own preload, set on its first call, imports every optional package it
    # knows of (pandas among them, 2-15 s) into this process; ours replaces it, so
    # Dask is told it is set already.
    utils._forkserver_preload_set = True
    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        ctx = utils.get_mp_context()
    ctx.set_forkserver_preload(list(PRELOAD))  # no effect once the server runs
    return True


def _before_forking() -> None:
    """Do here, once, what each forked worker would do at its start (0.1-0.2 s each).

    Dask's worker reseeds numpy's random generator (importing ``numpy.random``) and
    sends the versions of its packages (read from their metadata, then cached) to the
    scheduler; the workers inherit both from this process.
    """
    import numpy.random  # noqa: F401
    from distributed.versions import get_versions

    get_versions()


def start_local_cluster(workers: int) -> Any:
    """Start a ``LocalCluster`` of ``workers`` single-threaded worker processes.

    The workers are forked from a forkserver that has imported :data:`PRELOAD`, or
    from this process when :func:`fork_workers` says so (:mod:`thrustalloc.forks`).

    Parameters
    ----------
    workers : int
        Worker processes.

    Returns
    -------
    distributed.LocalCluster
        Running; close it with ``close()``.

    Raises
    ------
    RuntimeError
        Dask's own, when the workers cannot start (for example a script that starts a
        cluster at import, outside ``if __name__ == "__main__":``).
    """
    import dask
    from distributed import LocalCluster

    settings: dict[str, Any] = {
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
        "distributed.worker.profile.enabled": False,
        "distributed.admin.system-monitor.gil.enabled": False,
        **CHORES,
    }
    forking = fork_workers()
    if forking:
        settings["distributed.worker.multiprocessing-method"] = "fork"
        _before_forking()
    elif _forkserver_preload():
        settings["distributed.worker.multiprocessing-method"] = "forkserver"
    # the guard only where this process forks (a forkserver is spawned, not forked)
    with dask.config.set(settings), safe_forks() if forking else contextlib.nullcontext():
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            # no dashboard; its HTTP server on a free port (8787 may be taken)
            dashboard_address=None,
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        )


class ClusterStart:
    """A local cluster being started in a background thread (:func:`start_local_cluster`).

    While it starts (2-3 s of CPU on one core), the chunks of work can run in this
    process (:func:`run_while_starting`), so the start-up costs almost nothing.

    Parameters
    ----------
    workers : int
        Worker processes.
    """

    def __init__(self, workers: int) -> None:
        # Dask's import (1-2 s, thousands of files) here, before any chunk runs: in the
        # thread, beside a chunk that holds the GIL, it takes many times longer.
        import distributed  # noqa: F401

        # one BLAS thread here, before any chunk runs beside the forks (thrustalloc.forks)
        self._blas = set_blas_threads(1) if fork_workers() else {}
        self._done = threading.Event()
        self._cluster: Any = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(
            target=self._run, args=(workers,), name="thrustalloc-cluster-start", daemon=True
        )
        self._thread.start()

    def _run(self, workers: int) -> None:
        try:
            self._cluster = start_local_cluster(workers)
        except BaseException as exc:  # handed to result()
            self._error = exc
        finally:
            self._done.set()

    def restore(self) -> None:
        """Give this process's BLAS back the threads it had (once the chunks here are done)."""
        set_blas_threads(self._blas)
        self._blas = {}

    def done(self) -> bool:
        """Whether the start has finished (the cluster runs, or it failed)."""
        return self._done.is_set()

    def result(self) -> Any:
        """The running cluster, once started; the start's own error if it failed."""
        self._done.wait()
        if self._error is not None:
            raise self._error
        return self._cluster


def run_while_starting(
    start: ClusterStart,
    call: Callable[[Any], Any],
    chunks: Iterator[Any],
    weight: Callable[[Any], int],
    bar: Any,
) -> Generator[Any, None, tuple[list[tuple[Future[Any], int]], bool]]:
    """Run chunks in this process, one at a time, until the cluster is up; yield their results.

    Each chunk runs in a thread so that the moment the cluster is up is seen at once:
    the chunk then running is handed back unfinished (it goes on here while the workers
    take the next ones), so no worker waits for it.

    Parameters
    ----------
    start : ClusterStart
        The cluster being started.
    call : callable
        ``call(chunk)`` runs one chunk.
    chunks : iterator
        Drawn one at a time.
    weight : callable
        Progress units of a chunk.
    bar : tqdm
        Updated as chunks finish.

    Returns
    -------
    running : list of (Future, int)
        The chunk still running here when the cluster came up (at most one) and its units.
    exhausted : bool
        Every chunk was drawn.
    """
    pool = ThreadPoolExecutor(1, thread_name_prefix="thrustalloc-chunk")
    try:
        while not start.done():
            try:
                chunk = next(chunks)
            except StopIteration:
                return [], True
            future = pool.submit(call, chunk)
            units = weight(chunk)
            while not future.done():
                if start.done():
                    return [(future, units)], False
                wait([future], timeout=0.02)
            bar.update(units)
            yield future.result()
        return [], False
    finally:
        pool.shutdown(wait=False)

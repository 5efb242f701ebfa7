"""Map chunks of work in-process or onto a Dask cluster, in chunk order, with progress.

The one place where thrustalloc decides *where* work runs. A study cuts its work into
chunks (a range of subsets, a block of demands, a batch of scenarios), hands a function
and the chunks to :func:`map_chunks` (or :func:`imap_chunks` to stream the results) and
gets the results back in chunk order, whatever ran them:

``scheduler=None``
    In-process, one chunk after the other (the default; nothing is started).
``scheduler="local"`` (or ``"local:N"``)
    A ``dask.distributed.LocalCluster`` on this machine, one single-threaded worker
    process per core (or ``N``), started for the call and closed after it.
``scheduler="tcp://host:port"``
    A running Dask scheduler. It is checked to answer within ``timeout`` seconds before
    any work is sent (:class:`~thrustalloc.errors.SchedulerError` if not).
a ``distributed.Client``
    Used as it is and left open.

Schedulers are resolved by ``thrustalloc.schedulers`` (whose names, and
:func:`~thrustalloc.validate.parse_positive_int`, this module also offers). Dask is
imported only when a scheduler other than ``None`` is asked for. The function
must be picklable (a module-level function or a :func:`functools.partial` of one) when it
runs on Dask. A ``context`` (a layout, a table) is sent to each worker once and passed as
the first argument: ``fn(context, chunk)``; without one, ``fn(chunk)``.

Results are yielded in chunk order. At most a few chunks per worker are in flight at a
time and the chunks are drawn lazily from the iterable, so memory stays bounded by a few
chunks and their results, however many chunks there are.

Progress is a ``tqdm`` bar on standard error with an estimate of the time left, shown
when ``progress=True``, or by default (``progress=None``) when standard error is a
terminal and the work lasts longer than :data:`PROGRESS_DELAY` seconds.
"""

from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from thrustalloc.dask_window import SharedContext, submit_windowed
from thrustalloc.errors import SchedulerError
from thrustalloc.interrupts import quiet_dask_cancel_race, sigint_blocked, sigint_held
from thrustalloc.progress import PROGRESS_DELAY, progress_bar
from thrustalloc.schedulers import CONNECT_TIMEOUT, Scheduler, resolve_scheduler
from thrustalloc.validate import parse_positive_int

__all__ = [
    "PROGRESS_DELAY",
    "ChunkRunner",
    "Scheduler",
    "imap_chunks",
    "map_chunks",
    "parse_positive_int",
    "progress_bar",
    "resolve_scheduler",
]

C = TypeVar("C")
R = TypeVar("R")


class ChunkRunner:
    """A context manager holding where chunks run (and a Dask client when there is one).

    Use it to run several maps on one cluster::

        with ChunkRunner("local") as run:
            a = run.map(fn, chunks_a)
            b = run.map(fn, chunks_b)

    Parameters
    ----------
    scheduler : see :func:`resolve_scheduler`
    timeout : float
        Seconds an address has to answer.

    Examples
    --------
    >>> from thrustalloc.parallel import ChunkRunner
    >>> with ChunkRunner() as run:  # no scheduler: in this process
    ...     run.map(sum, [[1, 2], [3, 4]]), run.workers
    ([3, 7], 1)
    """

    def __init__(self, scheduler: Any = None, *, timeout: float = CONNECT_TIMEOUT) -> None:
        self.scheduler = resolve_scheduler(scheduler, timeout=timeout)
        self._timeout = timeout
        self._client: Any = None
        self._cluster: Any = None
        self._own_client = False
        self._starting: Any = None  # a local cluster starting in the background
        self._shared = SharedContext()  # the last map's context, on every worker

    # ----------------------------------------------------------------- lifecycle
    def __enter__(self) -> ChunkRunner:
        if self.scheduler.kind == "local":  # started in the background; chunks run here meanwhile
            self._start_in_background()
        else:
            self.start()
        return self

    def _start_in_background(self) -> None:
        """Start the local cluster on a thread, its processes never seeing Ctrl-C.

        The thread, and the processes it starts, inherit ``SIGINT`` blocked
        (:func:`~thrustalloc.interrupts.sigint_blocked`): a Ctrl-C at the terminal,
        which goes to the whole process group, interrupts this process only, which then
        closes the cluster; the workers print nothing. multiprocessing's resource
        tracker unblocks ``SIGINT`` in the thread that starts it, so it is started first.
        """
        from multiprocessing import resource_tracker

        from thrustalloc.local_cluster import ClusterStart

        resource_tracker.ensure_running()
        with sigint_blocked():
            self._starting = ClusterStart(self.scheduler.workers)

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Start the cluster or connect to it (no-op in-process or when started).

        Interrupted (Ctrl-C) while starting, it leaves nothing it started running.
        """
        kind = self.scheduler.kind
        if kind == "inprocess" or self._client is not None:
            return
        if kind == "client":
            self._client = self.scheduler.client
            return
        try:
            self._start_dask(kind)
        except BaseException:
            self.close()
            raise

    def _start_dask(self, kind: str) -> None:
        from distributed import Client

        self._own_client = True  # what starts here is closed by close()
        quiet_dask_cancel_race()
        if kind == "local":
            try:
                if self._starting is None:
                    self._start_in_background()
                self._cluster = self._starting.result()
            except RuntimeError as exc:
                raise SchedulerError(
                    f"scheduler local: the Dask cluster did not start ({exc}); in a script, "
                    "call from under `if __name__ == '__main__':`"
                ) from None
            self._client = Client(self._cluster)
        else:
            try:
                self._client = Client(self.scheduler.address, timeout=self._timeout)
            except Exception as exc:  # checked to be a scheduler; it went away since
                raise SchedulerError(
                    f"scheduler {self.scheduler.address}: no Dask scheduler answers "
                    f"within {self._timeout:g} s ({type(exc).__name__}: {exc})"
                ) from None

    def close(self) -> None:
        """Close the client and cluster this runner started (not a client it was given).

        A Ctrl-C while closing is held back (``sigint_held``),
        so no worker of a local cluster outlives the runner.
        """
        with sigint_held():
            with contextlib.suppress(Exception):  # a client that went away has released it
                self._shared.release()
            if self._own_client and self._client is not None:
                self._client.close()
            if self._cluster is None and self._starting is not None:  # never used: let it start
                with contextlib.suppress(Exception):
                    self._cluster = self._starting.result()
            if self._cluster is not None:
                self._cluster.close()
            if self._starting is not None:
                self._starting.restore()
            self._client = self._cluster = self._starting = None
            self._own_client = False

    @property
    def workers(self) -> int:
        """Number of workers chunks are spread over (1 in-process)."""
        if self.scheduler.kind == "inprocess":
            return 1
        self.start()
        return max(1, len(self._client.scheduler_info().get("workers", {})))

    # ----------------------------------------------------------------- mapping
    def imap(
        self,
        fn: Callable[..., R],
        chunks: Iterable[C],
        *,
        context: Any = None,
        total: int | None = None,
        weight: Callable[[C], int] | None = None,
        progress: bool | None = None,
        desc: str = "",
        unit: str = "chunk",
        ordered: bool = True,
    ) -> Iterator[R]:
        """Yield ``fn(chunk)`` (or ``fn(context, chunk)``) for each chunk, in chunk order.

        Parameters
        ----------
        fn : callable
            Picklable when it runs on Dask.
        chunks : iterable
            Drawn lazily; a generator is fine.
        context : object, optional
            Passed as ``fn``'s first argument; sent once to each Dask worker.
        total : int, optional
            Total progress units (default: ``len(chunks)`` when it has one).
        weight : callable, optional
            Progress units of a chunk (default 1 per chunk), e.g. subsets in it.
        progress : bool, optional
            Show a progress bar (None: when standard error is a terminal).
        desc, unit : str
            Label and unit of the progress bar.
        ordered : bool
            False: on Dask, yield each result as soon as its chunk is done (the order
            may differ from the chunks'), so that work stopped early has lost only
            chunks still running.
        """
        if total is None and weight is None and hasattr(chunks, "__len__"):
            total = len(chunks)  # type: ignore[arg-type]
        bar = progress_bar(total, desc, progress=progress, unit=unit)
        try:
            if self.scheduler.kind == "inprocess":
                for chunk in chunks:
                    yield fn(chunk) if context is None else fn(context, chunk)
                    bar.update(1 if weight is None else weight(chunk))
            else:
                yield from self._dask_imap(fn, chunks, context, bar, weight, ordered)
        finally:
            bar.close()

    def map(self, fn: Callable[..., R], chunks: Iterable[C], **kwargs: Any) -> list[R]:
        """``list(self.imap(fn, chunks, **kwargs))``."""
        return list(self.imap(fn, chunks, **kwargs))

    def _dask_imap(
        self,
        fn: Callable[..., R],
        chunks: Iterable[C],
        context: Any,
        bar: Any,
        weight: Callable[[C], int] | None,
        ordered: bool = True,
    ) -> Iterator[R]:
        it = iter(chunks)
        pending: deque[tuple[Any, int]] = deque()
        exhausted = False
        if self._starting is not None and self._cluster is None:
            from thrustalloc.local_cluster import run_while_starting

            def call(chunk: C) -> R:
                return fn(chunk) if context is None else fn(context, chunk)

            running, exhausted = yield from run_while_starting(
                self._starting, call, it, (lambda _chunk: 1) if weight is None else weight, bar
            )
            pending.extend(running)  # still running here: its result comes first
            if exhausted and not pending:
                return
        self.start()
        client = self._client
        args = self._shared.args(client, context)
        try:
            yield from submit_windowed(
                client,
                fn,
                args,
                it,
                pending,
                2 * self.workers + 1,
                weight,
                bar,
                ordered,
                exhausted=exhausted,
            )
        except BaseException:  # nothing of this map stays on the cluster (Ctrl-C included)
            self._shared.release()
            raise


def imap_chunks(
    fn: Callable[..., R],
    chunks: Iterable[C],
    *,
    scheduler: Any = None,
    context: Any = None,
    total: int | None = None,
    weight: Callable[[C], int] | None = None,
    progress: bool | None = None,
    desc: str = "",
    unit: str = "chunk",
    ordered: bool = True,
) -> Iterator[R]:
    """Stream ``fn`` over ``chunks`` in chunk order (see :meth:`ChunkRunner.imap`).

    The scheduler is validated (and an address checked) when this is called, before any
    chunk is drawn; a cluster started for it is closed when the iteration ends.

    Examples
    --------
    >>> from thrustalloc.parallel import imap_chunks
    >>> list(imap_chunks(len, ["ab", "cde"]))
    [2, 3]
    """
    runner = ChunkRunner(scheduler)

    def gen() -> Iterator[R]:
        with runner:
            yield from runner.imap(
                fn,
                chunks,
                context=context,
                total=total,
                weight=weight,
                progress=progress,
                desc=desc,
                unit=unit,
                ordered=ordered,
            )

    return gen()


def map_chunks(
    fn: Callable[..., R],
    chunks: Iterable[C],
    *,
    scheduler: Any = None,
    context: Any = None,
    total: int | None = None,
    weight: Callable[[C], int] | None = None,
    progress: bool | None = None,
    desc: str = "",
    unit: str = "chunk",
) -> list[R]:
    """``fn`` applied to every chunk, results in chunk order.

    Parameters
    ----------
    fn : callable
        ``fn(chunk)``, or ``fn(context, chunk)`` when ``context`` is given. Picklable
        (module-level function or :func:`functools.partial`) for Dask.
    chunks : iterable
        The pieces of work, drawn lazily.
    scheduler : None, "local", "local:N", "tcp://host:port" or distributed.Client
        Where the chunks run (module docstring). Default: in-process.
    context : object, optional
        Shared read-only input, sent once per worker.
    total, weight, progress, desc, unit
        Progress bar (see :meth:`ChunkRunner.imap`).

    Returns
    -------
    list
        ``[fn(c) for c in chunks]`` in chunk order.

    Raises
    ------
    OptionError
        For a scheduler that is none of the accepted forms.
    SchedulerError
        For a scheduler address that does not answer.

    Examples
    --------
    >>> from thrustalloc.parallel import map_chunks
    >>> map_chunks(max, [[1, 5], [7, 2]])
    [5, 7]
    """
    with ChunkRunner(scheduler) as runner:
        return runner.map(
            fn,
            chunks,
            context=context,
            total=total,
            weight=weight,
            progress=progress,
            desc=desc,
            unit=unit,
        )

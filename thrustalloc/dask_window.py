"""A bounded window of chunks in flight on a Dask client, results as they are wanted.

The loop behind :meth:`thrustalloc.parallel.ChunkRunner.imap` on Dask: at most
``window`` chunks are submitted at a time, drawn lazily from the iterator, and their
results are yielded in chunk order (or, ``ordered=False``, as each finishes). Dask is
imported only when this runs.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["SharedContext", "submit_windowed"]


class SharedContext:
    """A map's context, scattered once to every worker and kept for the next map.

    Successive maps of one :class:`~thrustalloc.parallel.ChunkRunner` often share
    their context (a sweep's tables, for each subset size): it is sent once, and
    released when another context comes, on :meth:`release` or when a map fails.

    Examples
    --------
    >>> shared = SharedContext()
    >>> shared.args(None, None)  # no context: no leading argument
    ()
    >>> shared.release()
    """

    def __init__(self) -> None:
        self._context: Any = None
        self._args: tuple[Any, ...] = ()

    def args(self, client: Any, context: Any) -> tuple[Any, ...]:
        """The leading arguments of a map with this context: its future(s) on ``client``."""
        if context is None:
            return ()
        if self._context is not context or not self._args:
            self.release()
            # a tuple or list is scattered item by item (a list of futures)
            self._args = (client.scatter(context, broadcast=True, hash=False),)
            self._context = context
        return self._args

    def release(self) -> None:
        """Release the context on the cluster."""
        for arg in self._args:
            for future in arg if isinstance(arg, (list, tuple)) else [arg]:
                future.release()
        self._context, self._args = None, ()


def submit_windowed(
    client: Any,
    fn: Callable[..., Any],
    args: tuple[Any, ...],
    chunks: Iterator[Any],
    pending: deque[tuple[Any, int]],
    window: int,
    weight: Callable[[Any], int] | None,
    bar: Any,
    ordered: bool = True,
    *,
    exhausted: bool = False,
) -> Iterator[Any]:
    """Yield ``fn(*args, chunk)`` for each chunk, keeping ``window`` chunks in flight.

    Parameters
    ----------
    client : distributed.Client
        Where chunks are submitted.
    fn : callable
        Run on a worker as ``fn(*args, chunk)``.
    args : tuple
        Leading arguments (scattered futures, for example).
    chunks : iterator
        Drawn one at a time, only when the window has room.
    pending : deque of (future, units)
        Work already running (a future, or an object with ``done()`` and ``result()``
        that ran here); yielded first. Whatever is still pending when the generator is
        closed or fails is cancelled.
    window : int
        Chunks in flight at most.
    weight : callable or None
        Progress units of a chunk (1 when None).
    bar : progress bar
        Its ``update(units)`` is called per result.
    ordered : bool
        False: yield each result as soon as its chunk is done.
    exhausted : bool
        True when ``chunks`` has nothing more to give.

    Examples
    --------
    >>> from collections import deque
    >>> from thrustalloc.progress import progress_bar
    >>> bar = progress_bar(0, "", progress=False)
    >>> list(submit_windowed(None, sum, (), iter([]), deque(), 3, None, bar))
    []
    """
    try:
        while True:
            while not exhausted and len(pending) < window:
                try:
                    chunk = next(chunks)
                except StopIteration:
                    exhausted = True
                    break
                future = client.submit(fn, *args, chunk, pure=False)
                pending.append((future, 1 if weight is None else weight(chunk)))
            if not pending:
                return
            k = 0 if ordered else next((j for j, (f, _) in enumerate(pending) if f.done()), 0)
            head, units = pending[k]
            if not head.done() and hasattr(head, "key"):  # a Dask future
                from distributed import wait

                wait([f for f, _ in pending if hasattr(f, "key")], return_when="FIRST_COMPLETED")
                continue
            del pending[k]
            result = head.result()  # one that runs here: waits for it
            if hasattr(head, "release"):
                head.release()
            bar.update(units)
            yield result
    finally:
        for future, _ in pending:
            future.cancel()

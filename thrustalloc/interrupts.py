"""Ctrl-C in long work: :class:`Interrupted` keeps what finished, :func:`sigint_held` defers it.

A long study (a campaign of runs, say) that is interrupted raises :class:`Interrupted`,
a ``KeyboardInterrupt`` that carries what had finished (``partial``), so a caller that
does not know about it still stops as on any Ctrl-C, and one that does can keep the
finished part. :func:`sigint_held` holds a second Ctrl-C back while a cluster is shut
down or a result file is written, so neither is left half done; :func:`sigint_blocked`
starts worker processes that never see Ctrl-C (the process that started them stops
them).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["Interrupted", "quiet_dask_cancel_race", "sigint_blocked", "sigint_held"]


class Interrupted(KeyboardInterrupt):
    """Work stopped by Ctrl-C (``SIGINT``); ``partial`` holds what had finished.

    Parameters
    ----------
    message : str
        What was stopped and how much had finished.
    partial : object
        The finished part, in the type the work returns (a campaign returns a
        ``Campaign`` with ``complete=False``); None when nothing had finished.

    Examples
    --------
    >>> exc = Interrupted("campaign: 3 of 10 runs finished", partial=[1, 2, 3])
    >>> isinstance(exc, KeyboardInterrupt), exc.partial
    (True, [1, 2, 3])
    """

    def __init__(self, message: str, partial: Any = None) -> None:
        super().__init__(message)
        self.partial = partial


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """Ignore Ctrl-C inside the block (main thread only; elsewhere a no-op).

    Used around shutting a cluster down and writing a result file after an
    interruption, so that a second Ctrl-C cannot leave workers running or a file cut.

    Examples
    --------
    >>> with sigint_held():
    ...     pass
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except (ValueError, OSError):  # no signals here (an embedded interpreter)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """Block ``SIGINT`` for the calling thread inside the block (POSIX main thread only).

    Threads and processes started inside the block inherit the blocked signal: a
    Ctrl-C at the terminal, which goes to every process of the foreground group,
    reaches only the process that started them, which then shuts them down. A Ctrl-C
    that came during the block is delivered when it ends.

    Examples
    --------
    >>> with sigint_blocked():
    ...     pass
    """
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = mask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, previous)


class _DaskCancelRace(logging.Filter):
    """Drop distributed's own error of a Ctrl-C that lands before its future exists.

    ``distributed.utils.sync`` answers a ``KeyboardInterrupt`` by scheduling a callback
    that cancels its future; when the interrupt comes before the future is assigned,
    that callback raises ``NameError`` and tornado logs a traceback of it. Nothing is
    lost (the interrupt itself goes on as usual); only that record is dropped.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError) or exc.__traceback__ is None:
            return True
        last = exc.__traceback__
        while last.tb_next is not None:
            last = last.tb_next
        code = last.tb_frame.f_code
        return not (code.co_name == "cancel" and code.co_filename.endswith("utils.py"))


def quiet_dask_cancel_race() -> None:
    """Install the filter of :class:`_DaskCancelRace` once on tornado's error logger.

    Examples
    --------
    >>> quiet_dask_cancel_race()
    >>> quiet_dask_cancel_race()  # a second call adds nothing
    >>> sum(isinstance(f, _DaskCancelRace)
    ...     for f in logging.getLogger("tornado.application").filters)
    1
    """
    log = logging.getLogger("tornado.application")
    if not any(isinstance(f, _DaskCancelRace) for f in log.filters):
        log.addFilter(_DaskCancelRace())

"""Worker processes forked from this process, at a moment when forking is safe.

A local Dask cluster (:mod:`thrustalloc.local_cluster`) starts its workers by forking
this process on Linux: a fork copies what is loaded (numpy, Dask, thrustalloc, numba's
compiled kernels) in a few milliseconds, where a fresh interpreter takes seconds to
import it all. A fork copies only the thread that forks, though, and any lock another
thread held at that instant stays held in the child for ever. Meanwhile the chunks of
work run here (:func:`~thrustalloc.local_cluster.run_while_starting`), on another
thread, and they may be loading a kernel or importing a module. So while
:func:`safe_forks` is active, a fork of this process first waits (at most
:data:`QUIET_TIMEOUT` seconds) until

* no thread holds numba's compiler lock (held while a kernel is compiled or loaded
  from numba's cache), and
* no other thread is importing a module (each import holds a lock of its own);
* no logging handler is writing (Dask logs to standard error from its event loop, and
  a child that inherits the stream's lock held hangs on its first line of log);

it holds both locks across the fork, and releases them in both processes after it.

A fork must not happen either while another thread is inside a BLAS call that uses
OpenBLAS's own threads: OpenBLAS stops its threads before a fork, and that call then
waits for them for ever (in this process). So this process's BLAS runs on one thread
while forks may come (:func:`safe_forks` sets it, and a cluster that starts in the
background sets it before any chunk runs here, until it is closed), and the calls are
made in the calling thread.

The child also keeps one BLAS thread (:func:`one_blas_thread`): OpenBLAS keeps the
thread count it read at start-up, and two workers with two BLAS threads each would ask
for four cores of two.
"""

from __future__ import annotations

import _imp
import contextlib
import ctypes
import logging
import os
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from importlib import _bootstrap  # type: ignore[attr-defined]
from typing import Any

__all__ = [
    "QUIET_TIMEOUT",
    "blas_threads",
    "can_fork",
    "one_blas_thread",
    "safe_forks",
    "set_blas_threads",
]

#: Seconds a fork waits at most for the other threads to leave numba and imports alone.
QUIET_TIMEOUT = 10.0

# Get- and set-thread-count entry points of the BLAS libraries numpy and scipy load.
_BLAS_ENTRIES = (
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads"),
    ("MKL_Get_Max_Threads", "MKL_Set_Num_Threads"),
)

_state: dict[str, Any] = {"active": 0, "registered": False, "held": []}
_lock = threading.Lock()


def can_fork() -> bool:
    """Whether workers are forked from this process (Linux: glibc, no macOS frameworks).

    Examples
    --------
    >>> import sys
    >>> can_fork() == sys.platform.startswith("linux")
    True
    """
    return sys.platform.startswith("linux") and hasattr(os, "register_at_fork")


def blas_threads() -> dict[str, int]:
    """The thread count of each BLAS library loaded in this process, by path.

    Examples
    --------
    >>> import numpy  # loads its BLAS
    >>> all(count >= 1 for count in blas_threads().values())
    True
    """
    return {path: int(getter()) for path, getter, _ in _blas_entries()}


def set_blas_threads(threads: int | Mapping[str, int]) -> dict[str, int]:
    """Set the thread count of each loaded BLAS library; return the counts before.

    Parameters
    ----------
    threads : int or mapping
        One count for all, or a count per library path (as :func:`blas_threads` gives).

    Examples
    --------
    >>> import numpy
    >>> before = set_blas_threads(1)
    >>> set(blas_threads().values()) <= {1}
    True
    >>> _ = set_blas_threads(before)
    """
    before = {}
    for path, getter, setter in _blas_entries():
        count = threads if isinstance(threads, int) else threads.get(path)
        if count is not None:
            before[path] = int(getter())
            setter(int(count))
    return before


def one_blas_thread() -> int:
    """Set every BLAS library loaded in this process to one thread; return how many.

    Examples
    --------
    >>> import numpy  # loads its BLAS
    >>> one_blas_thread() >= 0
    True
    """
    return len(set_blas_threads(1))


def _blas_entries() -> list[tuple[str, Any, Any]]:
    """(path, get-threads, set-threads) of each loaded BLAS library that has them."""
    found = []
    for path in _loaded_libraries(("blas", "mkl_rt")):
        try:
            lib = ctypes.CDLL(path)  # already loaded: the same handle
        except OSError:
            continue
        for get, put in _BLAS_ENTRIES:
            getter, setter = getattr(lib, get, None), getattr(lib, put, None)
            if getter is not None and setter is not None:
                found.append((path, getter, setter))
                break
    return found


def _loaded_libraries(keys: tuple[str, ...]) -> list[str]:
    """Paths of the shared libraries mapped in this process whose names hold a key."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            paths = {line.split()[-1] for line in maps if ".so" in line}
    except OSError:
        return []
    return sorted(p for p in paths if any(k in os.path.basename(p).lower() for k in keys))


@contextlib.contextmanager
def safe_forks() -> Iterator[None]:
    """While active, a fork of this process waits for a quiet moment (module docstring).

    Examples
    --------
    >>> import os
    >>> with safe_forks():  # forks made here, by any thread, are guarded
    ...     pass
    """
    if not can_fork():
        yield
        return
    with _lock:
        if not _state["registered"]:
            os.register_at_fork(
                before=_before_fork, after_in_parent=_release, after_in_child=_in_child
            )
            _state["registered"] = True
        _state["active"] += 1
    before, here = set_blas_threads(1), os.getpid()
    try:
        yield
    finally:
        if os.getpid() == here:  # not in a child forked inside the block
            set_blas_threads(before)
            with _lock:
                _state["active"] -= 1


def _compiler_lock() -> Any:
    """The compiler lock of numba, when numba is loaded (None otherwise)."""
    module = sys.modules.get("numba.core.compiler_lock")
    return None if module is None else module.global_compiler_lock


def _other_imports() -> bool:
    """Whether a thread other than this one is importing a module now."""
    me = threading.get_ident()
    for ref in list(getattr(_bootstrap, "_module_locks", {}).values()):
        lock = ref()
        owner = getattr(lock, "owner", None)
        if owner not in (None, 0, me):
            return True
    return False


def _log_handlers() -> list[Any]:
    """The logging handlers of this process (their locks are held while they write)."""
    return [h for ref in list(logging._handlerList) if (h := ref()) is not None]


def _before_fork() -> None:
    """Take numba's compiler lock and the import lock at a moment no other thread imports.

    Also every logging handler's lock: a handler writing to standard error (Dask logs
    from its event loop) holds the stream's own lock, which no fork may copy held.
    """
    if not _state["active"]:
        return
    handlers = _log_handlers()
    for handler in handlers:
        handler.acquire()
    _state["handlers"] = handlers
    for stream in (sys.stderr, sys.stdout):
        with contextlib.suppress(Exception):
            stream.flush()
    deadline = time.monotonic() + QUIET_TIMEOUT
    while True:
        compiler = _compiler_lock()
        if compiler is not None:
            compiler.acquire()
        _imp.acquire_lock()
        if not _other_imports() or time.monotonic() > deadline:
            _state["held"] = [compiler]
            return
        _imp.release_lock()
        if compiler is not None:
            compiler.release()
        time.sleep(0.001)


def _release() -> None:
    """Release what :func:`_before_fork` took (in the parent, and in the child)."""
    if not _state["held"]:
        return
    (compiler,) = _state["held"]
    _state["held"] = []
    _imp.release_lock()
    if compiler is not None:
        compiler.release()
    for handler in _state.pop("handlers", ()):
        handler.release()


def _in_child() -> None:
    """In a worker just forked: release the locks, one BLAS thread."""
    if not _state["held"]:
        return
    _state.pop("handlers", None)  # logging gives the child new handler locks itself
    _release()
    _state["active"] = 0  # the worker forks nothing of its own under this guard
    one_blas_thread()

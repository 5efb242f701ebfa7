"""Where work runs: :func:`resolve_scheduler` checks a scheduler given as text or object.

``None`` (or ``"none"``) is in-process, ``"local"`` / ``"local:N"`` a Dask
``LocalCluster`` on this machine (at most :func:`max_local_workers` workers), a
``"tcp://host:port"`` a running Dask scheduler, a ``distributed.Client`` is used as it
is. :mod:`thrustalloc.parallel` runs chunks of work on what this resolves.

An address is checked before any work is sent, whatever listens there, within
:data:`CONNECT_TIMEOUT` seconds in all: the TCP connection, then Dask's own handshake
and an ``identity`` request, which a Dask scheduler answers with its type. A closed
port, a server that accepts and never speaks, one that speaks another protocol (an
HTTP server, a proxy's answer) or a Dask worker instead of a scheduler is a
:class:`~thrustalloc.errors.SchedulerError` naming the address. ``local`` or an
address without Dask installed is a :class:`DaskUnavailable` naming the extra to install.
"""

from __future__ import annotations

import importlib.util
import os
import re
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

from thrustalloc._input import short
from thrustalloc.errors import OptionError, SchedulerError, ThrustAllocError
from thrustalloc.validate import parse_positive_int

__all__ = [
    "CONNECT_TIMEOUT",
    "DASK_EXTRA",
    "DaskUnavailable",
    "Scheduler",
    "cores",
    "max_local_workers",
    "require_dask",
    "resolve_scheduler",
]

#: Seconds a scheduler address has, in all, to accept the connection, complete Dask's
#: handshake and say it is a scheduler.
CONNECT_TIMEOUT = 5.0

#: The pip command that installs what a Dask scheduler needs.
DASK_EXTRA = 'pip install "thrustalloc[dask]"'


class DaskUnavailable(ThrustAllocError, ImportError):
    """A Dask scheduler was asked for, but Dask's ``distributed`` is not installed."""


_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")


def cores() -> int:
    """Cores this process may run on (the default number of local workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def max_local_workers() -> int:
    """Most workers of ``"local:N"``: four per core (more only add overhead).

    Examples
    --------
    >>> max_local_workers() == 4 * cores()
    True
    """
    return 4 * cores()


def require_dask(what: str) -> None:
    """Raise :class:`DaskUnavailable` unless Dask's ``distributed`` can be imported.

    Parameters
    ----------
    what : str
        What needs it, the start of the message (``"scheduler local"``).

    Raises
    ------
    DaskUnavailable
        Naming ``what`` and :data:`DASK_EXTRA`.

    Examples
    --------
    >>> require_dask("scheduler local")  # installed here: nothing happens
    """
    try:
        found = importlib.util.find_spec("distributed") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise DaskUnavailable(
            f"{what}: needs Dask's distributed, which is not installed; {DASK_EXTRA}"
        )


@dataclass(frozen=True)
class Scheduler:
    """Where chunks run: ``kind`` is ``"inprocess"``, ``"local"``, ``"address"`` or ``"client"``.

    Build it with :func:`resolve_scheduler`, which validates the text.

    Examples
    --------
    >>> from thrustalloc.parallel import resolve_scheduler
    >>> scheduler = resolve_scheduler("local:2")
    >>> scheduler.kind, scheduler.workers, str(scheduler)
    ('local', 2, 'local:2')
    """

    kind: str
    address: str | None = None
    workers: int | None = None
    client: Any = None

    def __str__(self) -> str:
        if self.kind == "local":
            return f"local:{self.workers}"
        if self.kind == "address":
            return str(self.address)
        return self.kind


def resolve_scheduler(
    scheduler: str | Scheduler | Any | None, *, timeout: float = CONNECT_TIMEOUT
) -> Scheduler:
    """Validate a scheduler (see the module docstring); check an address answers.

    Parameters
    ----------
    scheduler : None, "local", "local:N", "tcp://host:port", Scheduler or distributed.Client
        Where the work should run. ``None`` or ``"none"``: in-process.
    timeout : float
        Seconds an address has to accept a connection.

    Raises
    ------
    OptionError
        For text that is none of the forms above.
    SchedulerError
        For an address where nothing answers within ``timeout``.

    Examples
    --------
    >>> from thrustalloc.parallel import resolve_scheduler
    >>> resolve_scheduler(None).kind, resolve_scheduler("none").kind
    ('inprocess', 'inprocess')
    """
    if isinstance(scheduler, Scheduler):
        return scheduler
    if scheduler is None:
        return Scheduler("inprocess")
    if not isinstance(scheduler, str):
        if type(scheduler).__name__ == "Client" and hasattr(scheduler, "submit"):
            return Scheduler("client", client=scheduler)
        raise OptionError(
            f"scheduler {scheduler!r}: expected None, 'local', 'local:N', "
            "'tcp://host:port' or a distributed.Client"
        )
    text = scheduler.strip()
    if text.lower() in ("", "none", "inprocess", "in-process"):
        return Scheduler("inprocess")
    if text.lower() == "local" or text.lower().startswith("local:"):
        workers = cores()
        if text.lower() != "local":
            workers = parse_positive_int(text[6:], "scheduler local:N, N =")
            if workers > max_local_workers():
                raise OptionError(
                    f"scheduler {short(text)}: at most {max_local_workers()} local workers "
                    f"(4 per core on this machine's {cores()}); use fewer"
                )
        require_dask(f"scheduler {text}")
        return Scheduler("local", workers=workers)
    m = _ADDRESS.match(text)
    if m is None:
        raise OptionError(
            f"scheduler {scheduler!r}: expected 'local', 'local:N' or an address like "
            "tcp://127.0.0.1:8786"
        )
    require_dask(f"scheduler {text}")
    host, port = m.group(2).strip("[]"), int(m.group(3))
    _check_address(text, host, port, timeout)
    return Scheduler("address", address=text)


def _check_address(address: str, host: str, port: int, timeout: float) -> None:
    """A Dask scheduler answers at ``address`` within ``timeout`` s, or SchedulerError."""
    import distributed.comm  # before the clock starts: importing takes a second or two

    start = time.monotonic()
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise SchedulerError(
            f"scheduler {address}: does not answer within {timeout:g} s ({exc.strerror or exc}); "
            "start one with `dask scheduler`, or use 'local' or no scheduler"
        ) from None
    # what is left of the timeout, less a margin for the thread and its event loop
    left = max(timeout - (time.monotonic() - start) - 0.05, 0.05)
    kind = _identity(address, left, timeout, distributed.comm)
    if kind != "Scheduler":
        raise SchedulerError(
            f"scheduler {address}: is a Dask {short(kind)}, not a scheduler; give the "
            "scheduler's address (`dask scheduler` prints it)"
        )


def _identity(address: str, timeout: float, total: float, comm_module: Any) -> str:
    """The ``type`` a Dask server at ``address`` gives for itself, within ``timeout`` s.

    ``total`` is the whole time allowed (for the message).

    Runs on a thread of its own with its own event loop (the caller may be inside one,
    as a notebook is); every failure is a SchedulerError naming the address.
    """
    import asyncio

    outcome: dict[str, Any] = {}

    async def ask() -> str:
        from distributed.security import Security

        args = Security().get_connection_args("client")
        comm = await comm_module.connect(address, timeout=timeout, **args)
        try:
            await comm.write({"op": "identity", "reply": True})
            answer = await comm.read()
        finally:
            await comm.close()
        return str(answer.get("type", "server")) if isinstance(answer, dict) else "server"

    def probe() -> None:
        try:
            outcome["kind"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # whatever the server made the client raise
            outcome["error"] = exc

    thread = threading.Thread(target=probe, name="thrustalloc-scheduler-check", daemon=True)
    thread.start()
    thread.join(timeout + 0.02)
    error = outcome.get("error")
    if "kind" in outcome:
        return str(outcome["kind"])
    if error is None or isinstance(error, (asyncio.TimeoutError, TimeoutError)):
        raise SchedulerError(
            f"scheduler {address}: accepts connections but does not complete Dask's "
            f"handshake within {total:g} s; is a Dask scheduler listening there?"
        )
    detail = " ".join(str(error).split())
    if len(detail) > 60:
        detail = detail[:57] + "..."
    raise SchedulerError(
        f"scheduler {address}: answers, but not in Dask's protocol "
        f"({type(error).__name__}{': ' + detail if detail else ''}); is it a Dask scheduler?"
    )

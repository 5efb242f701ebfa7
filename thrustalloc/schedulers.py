"""Where work runs: :func:`resolve_scheduler` checks a scheduler given as text or object.

``None`` (or ``"none"``) is in-process, ``"local"`` / ``"local:N"`` a Dask
``LocalCluster`` on this machine, ``"tcp://host:port"`` a running Dask scheduler
(checked to answer before any work is sent), a ``distributed.Client`` is used as it
is. :mod:`thrustalloc.parallel` runs chunks of work on what this resolves.
"""

from __future__ import annotations

import os
import re
import socket
from dataclasses import dataclass
from typing import Any

from thrustalloc.errors import OptionError, SchedulerError
from thrustalloc.validate import parse_positive_int

__all__ = ["CONNECT_TIMEOUT", "Scheduler", "cores", "resolve_scheduler"]

#: Seconds a scheduler address has to answer before it is reported as not answering.
CONNECT_TIMEOUT = 5.0

_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")


def cores() -> int:
    """Cores this process may run on (the default number of local workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Scheduler:
    """Where chunks run: ``kind`` is ``"inprocess"``, ``"local"``, ``"address"`` or ``"client"``.

    Build it with :func:`resolve_scheduler`, which validates the text.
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
    if text.lower() == "local":
        return Scheduler("local", workers=cores())
    if text.lower().startswith("local:"):
        return Scheduler("local", workers=parse_positive_int(text[6:], "scheduler local:N, N ="))
    m = _ADDRESS.match(text)
    if m is None:
        raise OptionError(
            f"scheduler {scheduler!r}: expected 'local', 'local:N' or an address like "
            "tcp://127.0.0.1:8786"
        )
    host, port = m.group(2).strip("[]"), int(m.group(3))
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise SchedulerError(
            f"scheduler {text}: does not answer within {timeout:g} s ({exc.strerror or exc}); "
            "start one with `dask scheduler`, or use 'local' or no scheduler"
        ) from None
    return Scheduler("address", address=text)

"""Import matplotlib on demand, with a clear message when it is missing."""

from __future__ import annotations

from types import ModuleType

from thrustalloc.errors import ThrustAllocError

__all__ = ["PlotUnavailable", "require_matplotlib"]


class PlotUnavailable(ThrustAllocError, ImportError):
    """matplotlib is not installed."""


def require_matplotlib() -> ModuleType:
    """Return ``matplotlib.pyplot`` (non-interactive backend unless one is set).

    Without a writable home folder matplotlib keeps its caches in a temporary folder
    and says so in a warning of two lines; that warning is held back here, so that a
    command's output stays one line of error or none.

    Raises
    ------
    PlotUnavailable
        With the pip command that installs it.

    Examples
    --------
    >>> from thrustalloc.plots import require_matplotlib
    >>> require_matplotlib().__name__
    'matplotlib.pyplot'
    """
    import logging

    log = logging.getLogger("matplotlib")
    level = log.level
    log.setLevel(logging.ERROR)  # not "mkdir -p failed ... created a temporary cache"
    try:
        try:
            import matplotlib
        except ImportError:
            raise PlotUnavailable(
                "plotting needs matplotlib: "
                'pip install "thrustalloc[plot]" (or pip install matplotlib)'
            ) from None
        if matplotlib.get_backend().lower() not in ("agg",) and not _interactive():
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    finally:
        log.setLevel(level)
    return plt


def _interactive() -> bool:
    import sys

    return "ipykernel" in sys.modules or hasattr(sys, "ps1")

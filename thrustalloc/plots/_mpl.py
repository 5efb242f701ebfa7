"""Import matplotlib on demand, with a clear message when it is missing."""

from __future__ import annotations

from types import ModuleType

from thrustalloc.errors import ThrustAllocError

__all__ = ["PlotUnavailable", "require_matplotlib"]


class PlotUnavailable(ThrustAllocError, ImportError):
    """matplotlib is not installed."""


def require_matplotlib() -> ModuleType:
    """Return ``matplotlib.pyplot`` (non-interactive backend unless one is set).

    Raises
    ------
    PlotUnavailable
        With the pip command that installs it.
    """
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

    return plt


def _interactive() -> bool:
    import sys

    return "ipykernel" in sys.modules or hasattr(sys, "ps1")

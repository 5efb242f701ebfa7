"""The exception hierarchy of thrustalloc.

Every exception the project raises derives from :class:`ThrustAllocError` and also
from the built-in exception a caller would expect, so ``except ValueError`` keeps
working for code that does not know the project.
"""

from __future__ import annotations

__all__ = [
    "AllocationError",
    "BackendError",
    "BackendNotFound",
    "ConfigError",
    "DemandError",
    "OptionError",
    "SchedulerError",
    "ThrustAllocError",
]


class ThrustAllocError(Exception):
    """Base class of every error raised by thrustalloc."""


class ConfigError(ThrustAllocError, ValueError):
    """A thruster layout (file or arguments) is invalid."""


class DemandError(ThrustAllocError, ValueError):
    """A demand file or a requested wrench is invalid."""


class OptionError(ThrustAllocError, ValueError, TypeError):
    """An allocator name, an option or an option value is invalid.

    Also a ``TypeError``: an unknown keyword option is what Python reports as one.
    """


class BackendNotFound(ThrustAllocError, ImportError):
    """A solver backend was asked for but is not installed or not known."""


class BackendError(ThrustAllocError, RuntimeError):
    """A solver backend raised an error of its own while solving."""


class AllocationError(ThrustAllocError, RuntimeError):
    """An allocation is not a valid answer (raised by ``Allocation.raise_for_status``)."""


class SchedulerError(ThrustAllocError, ConnectionError):
    """A Dask scheduler was asked for but does not answer (or the cluster failed)."""

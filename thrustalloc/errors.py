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
    """Base class of every error raised by thrustalloc.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> try:
    ...     ta.allocator("lp", ta.load_config("paper16")).allocate([0, 0, 0, 1, 0])
    ... except ta.ThrustAllocError as exc:
    ...     print(type(exc).__name__)
    DemandError
    """


class ConfigError(ThrustAllocError, ValueError):
    """A thruster layout (file or arguments) is invalid.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> try:
    ...     ta.ThrusterConfig(["A"], [[0, 0, 0]], [[2.0, 0, 0]], f_max=0.04)
    ... except ta.ConfigError as exc:
    ...     print(exc)
    thruster 'A' (#1): direction has norm 2, expected a unit vector within 0.001 (divide it by its norm)
    """  # noqa: E501


class DemandError(ThrustAllocError, ValueError):
    """A demand file or a requested wrench is invalid.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> lp = ta.allocator("lp", ta.load_config("paper16"))
    >>> try:
    ...     lp.allocate([0, 0, float("nan"), 0, 0, 0])
    ... except ValueError as exc:  # a DemandError is a ValueError too
    ...     print(type(exc).__name__)
    DemandError
    """


class OptionError(ThrustAllocError, ValueError, TypeError):
    """An allocator name, an option or an option value is invalid.

    Also a ``TypeError``: an unknown keyword option is what Python reports as one.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> try:
    ...     ta.allocator("lp", ta.load_config("paper16"), max_rate=0.02)
    ... except ta.OptionError as exc:
    ...     print(exc)
    lp: max_rate given without dt; give the control period dt (s) with it, e.g. dt=0.1
    """


class BackendNotFound(ThrustAllocError, ImportError):
    """A solver backend was asked for but is not installed or not known.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> try:
    ...     ta.allocator("lp", ta.load_config("paper16"), backend="no-such-solver")
    ... except ta.BackendNotFound as exc:
    ...     print(type(exc).__name__, isinstance(exc, ImportError))
    BackendNotFound True
    """


class BackendError(ThrustAllocError, RuntimeError):
    """A solver backend raised an error of its own while solving.

    Examples
    --------
    >>> from thrustalloc.errors import BackendError
    >>> err = BackendError("highs: passModel failed")
    >>> isinstance(err, RuntimeError), str(err)
    (True, 'highs: passModel failed')
    """


class AllocationError(ThrustAllocError, RuntimeError):
    """An allocation is not a valid answer (raised by ``Allocation.raise_for_status``).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> pinv = ta.allocator("pinv", ta.load_config("paper16"))
    >>> result = pinv.allocate([0, 0, 0, 0.01, 0, 0])  # pinv pulls on some thrusters
    >>> try:
    ...     result.raise_for_status()
    ... except ta.AllocationError as exc:
    ...     print(result.status.value)
    out_of_limits
    """


class SchedulerError(ThrustAllocError, ConnectionError):
    """A Dask scheduler was asked for but does not answer (or the cluster failed).

    Examples
    --------
    >>> from thrustalloc.errors import SchedulerError
    >>> err = SchedulerError("tcp://127.0.0.1:1: no Dask scheduler answers")
    >>> isinstance(err, ConnectionError)
    True
    """

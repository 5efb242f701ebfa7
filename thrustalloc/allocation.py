"""The result of one allocation: :class:`Allocation` and its :class:`Status`."""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.diagnostics import cdop
from thrustalloc.errors import AllocationError
from thrustalloc.numeric import norm

__all__ = [
    "ACTIVE_RTOL",
    "LIMIT_RTOL",
    "Allocation",
    "Status",
    "allocation_from",
    "limit_band",
    "limit_violations",
]

FloatArray = NDArray[np.float64]

#: A thruster is *active* when ``|F_i| > ACTIVE_RTOL * f_max_i``.
ACTIVE_RTOL = 1e-6

#: A thrust is within limits when ``f_min - LIMIT_RTOL*f_max <= F <= f_max + LIMIT_RTOL*f_max``.
LIMIT_RTOL = 1e-9


class Status(str, enum.Enum):
    """What an allocation is worth.

    OPTIMAL
        Within limits and the demand is met (to solver tolerance).
    SATURATED
        The demand is outside what the thrusters can make; the thrusts are within
        limits and give the best attainable wrench the allocator defines.
    OUT_OF_LIMITS
        The method commanded a thrust below ``f_min`` or above ``f_max``: not an answer
        real thrusters can execute (the pseudo-inverse does this).
    FAILED
        The allocator or its solver produced no usable answer.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> ta.Status("saturated") is ta.Status.SATURATED, ta.Status.OPTIMAL.value
    (True, 'optimal')
    """

    OPTIMAL = "optimal"
    SATURATED = "saturated"
    OUT_OF_LIMITS = "out_of_limits"
    FAILED = "failed"

    def __str__(self) -> str:
        return self.value


def limit_band(
    rated: FloatArray, f_min: FloatArray, f_max: FloatArray, slack: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """The band of thrusts within limits: ``(f_min - s, f_max + s)``, ``s = LIMIT_RTOL * rated``.

    The slack is relative to the rated thrust, so a thruster switched off (limits 0 and
    0) still allows round-off.

    Parameters
    ----------
    rated : ndarray, shape (n,)
        The layout's ``f_max``, N.
    f_min, f_max : ndarray, shape (n,)
        The limits in force, N.
    slack : ndarray, shape (n,), optional
        ``LIMIT_RTOL * rated``, when the caller keeps it (computed otherwise).

    Returns
    -------
    lo, hi : ndarray, shape (n,)
        A thrust ``F`` is within limits when ``lo <= F <= hi``.

    Examples
    --------
    >>> import numpy as np
    >>> lo, hi = limit_band(np.array([1.0]), np.array([0.0]), np.array([0.5]))
    >>> float(lo[0]), float(hi[0])
    (-1e-09, 0.500000001)
    """
    if slack is None:
        slack = LIMIT_RTOL * rated
    return f_min - slack, f_max + slack


def limit_violations(
    config: ThrusterConfig,
    thrusts: FloatArray,
    f_min: FloatArray | None = None,
    f_max: FloatArray | None = None,
) -> str:
    """Describe every thrust outside its limits, or return ``""`` when all are within.

    Parameters
    ----------
    config : ThrusterConfig
        Supplies the names and, unless given, the limits.
    thrusts : ndarray, shape (n,)
        Commanded thrusts, N.
    f_min, f_max : ndarray, shape (n,), optional
        The limits in force (default: the config's).
    """
    f_min = config.f_min if f_min is None else f_min
    f_max = config.f_max if f_max is None else f_max
    lo, hi = limit_band(config.f_max, f_min, f_max)
    low = thrusts < lo
    high = thrusts > hi
    if not (low.any() or high.any()):
        return ""
    parts = []
    for i in np.flatnonzero(low | high):
        if low[i]:
            parts.append(f"{config.names[i]} = {thrusts[i]:.6g} N < f_min {f_min[i]:g} N")
        else:
            parts.append(f"{config.names[i]} = {thrusts[i]:.6g} N > f_max {f_max[i]:g} N")
    return "thrust outside limits: " + "; ".join(parts)


_NO_OPTIONS: Mapping[str, Any] = MappingProxyType({})


_F64 = np.dtype(np.float64)

#: The fields of an :class:`Allocation`, in the order of its ``__init__``.
_FIELDS = (
    *("thrusts", "requested", "status", "allocator", "config", "options", "backend"),
    *("solve_time", "iterations", "message", "fallback_reason", "error_bound", "error_gap"),
)


def _readonly(a: Any) -> FloatArray:
    """A read-only float copy of ``a`` that cannot be made writeable again.

    The array is a view of an immutable ``bytes`` buffer, so
    ``setflags(write=True)`` raises (cheaper than a copy plus a flag).
    """
    if a.__class__ is np.ndarray and a.dtype is _F64 and a.ndim == 1:
        if a.base.__class__ is bytes:  # already a view of immutable bytes
            return a
        return np.frombuffer(a.tobytes())
    return locked(a)


@dataclass(frozen=True, eq=False, init=False)
class Allocation:
    """Thrusts for one demanded wrench, with what they achieve and how they were found.

    Attributes
    ----------
    thrusts : ndarray, shape (n,)
        Commanded thrust of each thruster of ``config``, N (read-only).
    requested : ndarray, shape (6,)
        The demanded wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (read-only).
    status : Status
        See :class:`Status`. Only ``OPTIMAL`` and ``SATURATED`` are executable answers.
    allocator : str
        Registered name of the allocator that produced it.
    config : ThrusterConfig
        The layout the thrusts refer to.
    options : Mapping
        The allocator's options (read-only).
    backend : str
        Solver backend used, or ``""`` for closed-form allocators.
    solve_time : float
        Wall-clock seconds of the whole ``allocate()`` call.
    iterations : int
        Solver iterations, -1 when not applicable.
    message : str
        Why the status is what it is (empty for a plain optimum).
    fallback_reason : str
        Empty when the allocator's first backend answered; otherwise why each backend
        before ``backend`` in the fallback chain did not (one ``backend: reason`` per
        backend, ``"; "``-separated).
    error_bound : float
        Of a ``saturated`` ``lp`` or ``qp`` answer: a lower bound, proved from a dual
        direction, on the least weighted wrench error within the limits (L1 for ``lp``,
        L2 for ``qp``, torque rows over the characteristic length), N; else ``nan``.
    error_gap : float
        The answer's weighted error minus ``error_bound``, N; with ``saturation=
        "nearest"`` within the tolerance of ``thrustalloc.allocators.certificate``.

    Notes
    -----
    ``thrusts`` (of an allocator's answer), ``achieved``, ``residual``, ``active`` and
    ``cdop`` are computed on first access, so the control-loop hot path pays only for what it
    reads. The arrays are private read-only copies (views of immutable bytes:
    ``setflags(write=True)`` raises). Allocations pickle and deep-copy.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> result = ta.allocator("lp", config).allocate([0, 0, 0, 0.01, 0, 0])
    >>> result.status.value, result.fuel, result.active
    ('optimal', 0.01, (0, 1))
    >>> result.residual_torque, result.residual_force
    (0.0, 0.0)
    """

    thrusts: FloatArray
    requested: FloatArray
    status: Status
    allocator: str
    config: ThrusterConfig = field(repr=False)
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    backend: str = ""
    solve_time: float = float("nan")
    iterations: int = -1
    message: str = ""
    fallback_reason: str = ""
    error_bound: float = math.nan
    error_gap: float = math.nan

    def __init__(
        self,
        thrusts: FloatArray,
        requested: FloatArray,
        status: Status,
        allocator: str,
        config: ThrusterConfig,
        options: Mapping[str, Any] = _NO_OPTIONS,
        backend: str = "",
        solve_time: float = float("nan"),
        iterations: int = -1,
        message: str = "",
        fallback_reason: str = "",
        error_bound: float = math.nan,
        error_gap: float = math.nan,
    ) -> None:
        # Written straight into the instance dict: the frozen __setattr__ costs
        # microseconds per field on the hot path.
        thrusts = _readonly(thrusts)
        requested = _readonly(requested)
        self.__dict__.update(
            thrusts=thrusts,
            requested=requested,
            status=status,
            allocator=allocator,
            config=config,
            options=options,
            backend=backend,
            solve_time=solve_time,
            iterations=iterations,
            message=message,
            fallback_reason=fallback_reason,
            error_bound=float(error_bound),
            error_gap=float(error_gap),
        )

    def __reduce__(self) -> tuple[Any, ...]:
        args = [getattr(self, name) for name in _FIELDS]
        args[5] = {  # options: a plain dict that pickles
            k: dict(v) if isinstance(v, MappingProxyType) else v for k, v in self.options.items()
        }
        return (_rebuild_allocation, tuple(args))

    @cached_property
    def achieved(self) -> FloatArray:
        """Wrench the thrusts produce, ``D @ thrusts``."""
        return _readonly(self.config.D @ self.thrusts)

    @cached_property
    def residual(self) -> FloatArray:
        """``achieved - requested``, shape (6,)."""
        return _readonly(self.achieved - self.requested)

    @property
    def residual_torque(self) -> float:
        """Norm of the torque residual, N·m."""
        return norm(self.residual[:3])

    @property
    def residual_force(self) -> float:
        """Norm of the force residual, N."""
        return norm(self.residual[3:])

    @cached_property
    def active(self) -> tuple[int, ...]:
        """Indices (0-based, config order) of thrusters with ``|F_i| > ACTIVE_RTOL*f_max_i``."""
        return tuple(
            np.flatnonzero(np.abs(self.thrusts) > ACTIVE_RTOL * self.config.f_max).tolist()
        )

    @cached_property
    def cdop(self) -> float:
        """CDOP of the active thrusters (:func:`thrustalloc.cdop`)."""
        return cdop(self.config, np.array(self.active, dtype=np.intp))

    @property
    def fuel(self) -> float:
        """Sum of thrusts, N (proportional to propellant flow at equal specific impulse)."""
        return float(self.thrusts.sum())

    @property
    def valid(self) -> bool:
        """True when the thrusts are an executable answer (optimal or saturated)."""
        return self.status in (Status.OPTIMAL, Status.SATURATED)

    def raise_for_status(self) -> Allocation:
        """Return ``self`` if optimal; raise :class:`AllocationError` otherwise."""
        if self.status is not Status.OPTIMAL:
            raise AllocationError(f"{self.allocator}: {self.status.value}: {self.message}")
        return self

    def __repr__(self) -> str:
        return (
            f"Allocation({self.allocator}, {self.status.value}, fuel={self.fuel:.6g} N, "
            f"|residual|={norm(self.residual):.3g}, active={len(self.active)})"
        )


class _FromBytes:
    """A field kept as bytes until first read, then a read-only array (cached)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.key = "_" + name

    def __get__(self, obj: Any, cls: type | None = None) -> Any:
        if obj is None:
            return self
        value = obj.__dict__[self.name] = np.frombuffer(obj.__dict__[self.key])
        return value


# The class attribute is the lazy reader: an instance built by allocation_from() holds
# the bytes; one built by __init__ the array itself (the instance dict comes first).
Allocation.thrusts = _FromBytes("thrusts")  # type: ignore[assignment, misc]

_new = object.__new__
_set_dict = object.__setattr__  # past the frozen dataclass's __setattr__


def allocation_from(*values: Any) -> Allocation:
    """The :class:`Allocation` an allocator returns, built as cheaply as Python can.

    ``values`` are the thirteen fields in the order of ``Allocation(...)``, with the
    thrusts as the bytes of a float64 array (made an array when first read) and the
    requested wrench a read-only view of immutable bytes (as ``wrench_and_size`` gives).

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> cfg = ta.load_config("paper16")
    >>> c = np.frombuffer(np.zeros(6).tobytes())
    >>> a = allocation_from(np.zeros(16).tobytes(), c, Status.OPTIMAL, "lp", cfg, {}, "",
    ...                     0.0, 0, "", "", math.nan, math.nan)
    >>> a.thrusts.shape, a.thrusts.flags.writeable
    ((16,), False)
    """
    x, c, status, name, config, options, backend, t, its, message, why, bound, gap = values
    a = _new(Allocation)
    d = {  # one dict display, set as the instance dict: the cheapest way to 13 fields
        "_thrusts": x,
        "requested": c,
        "status": status,
        "allocator": name,
        "config": config,
        "options": options,
        "backend": backend,
        "solve_time": t,
        "iterations": its,
        "message": message,
        "fallback_reason": why,
        "error_bound": bound,
        "error_gap": gap,
    }
    _set_dict(a, "__dict__", d)
    return a


def _rebuild_allocation(*args: Any) -> Allocation:
    """Unpickle an :class:`Allocation` (options back to a read-only mapping)."""
    values = list(args)
    values[5] = MappingProxyType(
        {k: MappingProxyType(v) if isinstance(v, dict) else v for k, v in values[5].items()}
    )
    return Allocation(*values)

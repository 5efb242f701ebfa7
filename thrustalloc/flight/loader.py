"""The generated C allocator, compiled and loaded with ctypes, behind the allocator interface.

:class:`FlightAllocator` generates the C pair of a layout, builds it with the system C
compiler (once; see :mod:`thrustalloc.flight.compiler`) and calls it: every answer,
status, limit and rate window comes from the C code; Python validates arguments as the
library does and wraps the results in :class:`~thrustalloc.allocation.Allocation` and
:class:`~thrustalloc.allocators.batch.AllocationBatch`.
"""

from __future__ import annotations

import ctypes
import threading
from time import perf_counter
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation, Status
from thrustalloc.allocators.base import HUGE_FACTOR
from thrustalloc.allocators.batch import AllocationBatch, check_wrenches
from thrustalloc.allocators.limits import Limits, limit_tables, parse_limits, rate_limit
from thrustalloc.config import ThrusterConfig, locked, wrench_and_size
from thrustalloc.errors import OptionError
from thrustalloc.flight.abi import bind
from thrustalloc.flight.compiler import build_library
from thrustalloc.flight.generate import ITERATION_BOUND, flight_data, valid_prefix
from thrustalloc.flight.render import render

__all__ = ["FlightAllocator"]

FloatArray = NDArray[np.float64]

#: Status of each C status code.
STATUSES = (Status.OPTIMAL, Status.SATURATED, Status.FAILED)
#: C status code -> code of :data:`thrustalloc.allocators.batch.STATUS_CODES`.
_BATCH_CODE = np.array([0, 1, 3], dtype=np.int8)


def _rebuild(
    config: ThrusterConfig,
    options: dict[str, Any],
    prefix: str,
    limits: tuple[FloatArray, FloatArray] | None,
    state: bytes | None = None,
) -> FlightAllocator:
    obj = FlightAllocator(config, prefix=prefix, **options)
    if state is not None:  # the C state whole: limits, rate window, previous command
        obj._restore_state(state)
    elif limits is not None:
        obj.set_limits(*limits)
    return obj


class FlightAllocator:
    """The ``lp`` allocator of one layout, run by its generated C code.

    Built from the layout and the ``lp`` options: generates ``prefix.h`` and
    ``prefix.c`` (:func:`~thrustalloc.flight.export_c` writes the same pair), compiles
    them with the system C compiler into a cache folder and loads the library. Each
    call goes to the C function; statuses are those of the library (``optimal``,
    ``saturated``, ``failed`` with the command ``f_min``).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    weights, length, max_rate, dt
        The options of :class:`~thrustalloc.allocators.lp.LpAllocator` of the same
        names (checked by it).
    prefix : str, default "thrustalloc_lp"
        Prefix of the C names.

    Raises
    ------
    CompilerNotFound
        No C compiler on this machine.
    OptionError, ConfigError
        Options or a layout the ``lp`` allocator refuses, or ``D`` of rank below 6.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.flight import FlightAllocator
    >>> alloc = FlightAllocator(ta.load_config("paper16"))
    >>> a = alloc.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    >>> a.status.value, round(a.fuel, 6)
    ('optimal', 0.06)
    >>> alloc.allocate([0, 0, 0, 1.0, 0, 0]).status.value
    'saturated'
    """

    name = "lp"
    backend = "flight"
    claims_limits = True

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        weights: ArrayLike | None = None,
        length: float | None = None,
        max_rate: ArrayLike | None = None,
        dt: float | None = None,
        prefix: str = "thrustalloc_lp",
    ) -> None:
        self.prefix = valid_prefix(prefix)
        data = flight_data(config, weights=weights, length=length, max_rate=max_rate, dt=dt)
        self._config = config
        self._options = MappingProxyType(dict(data.options))
        self.header, self.source = render(data, self.prefix)
        self.library = build_library(self.prefix, self.header, self.source)
        self._lib = ctypes.CDLL(str(self.library))
        self._fn, self._state = bind(self._lib, self.prefix, config.n)
        self._ptr = ctypes.addressof(self._state)
        n = config.n
        a, b = ITERATION_BOUND
        #: Pivots one call may use (the header's ``PREFIX_MAX_ITERATIONS``).
        self.max_iterations = a * (n + 13) + b
        self._huge = data.scalars["HUGE"]
        self._rate = rate_limit(config, max_rate, dt, "lp")[0]
        self._tables = limit_tables(config)
        self._out = np.empty(n)
        self._lock = threading.RLock()  # every read and write of the C state
        self._fn["init"](self._ptr)

    # ------------------------------------------------------------------ interface
    @property
    def config(self) -> ThrusterConfig:
        """The layout."""
        return self._config

    @property
    def options(self) -> MappingProxyType:
        """The ``lp`` options (``weights``, ``length``, ``max_rate``, ``dt``)."""
        return self._options

    @property
    def state_bytes(self) -> int:
        """``sizeof(prefix_state)``: all the memory one allocator uses, bytes."""
        return ctypes.sizeof(self._state)

    def _arrays(self, lo: str, hi: str) -> Limits:
        """Read-only copies of two fields of the C state, read together."""
        with self._lock:
            return Limits(*(locked(getattr(self._state, field)) for field in (lo, hi)))

    @property
    def limits(self) -> Limits:
        """The limits set, ``(f_min, f_max)``, N (read-only copies of one whole set)."""
        return self._arrays("f_min_set", "f_max_set")

    @property
    def in_force(self) -> Limits:
        """The limits in force in the last call (the rate window), ``(f_min, f_max)``, N."""
        return self._arrays("f_min", "f_max")

    @property
    def f_min(self) -> FloatArray:
        """Minimum thrusts in force in the last call (the rate window), N."""
        return self.in_force.f_min

    @property
    def f_max(self) -> FloatArray:
        """Maximum thrusts in force in the last call (the rate window), N."""
        return self.in_force.f_max

    def set_limits(self, f_min: Any = None, f_max: Any = None) -> None:
        """Change the thrust limits for every following call (C ``prefix_set_limits``).

        Parameters
        ----------
        f_min, f_max : array_like of shape (n,), mapping, or None
            As :meth:`Allocator.set_limits <thrustalloc.allocators.base.Allocator.set_limits>`:
            one value per thruster, or a mapping by name or index; ``None`` keeps.

        Raises
        ------
        OptionError
            Limits the library refuses (the same rules the C code applies).

        Examples
        --------
        >>> import thrustalloc as ta
        >>> alloc = FlightAllocator(ta.load_config("paper16"))
        >>> alloc.set_limits(f_max={"T1": 0.0, "T2": 0.02})
        >>> alloc.limits[1][:3].tolist()
        [0.0, 0.02, 0.04]
        """
        with self._lock:
            lo, hi = parse_limits(
                self._config,
                f_min,
                f_max,
                np.array(self._state.f_min_set),
                np.array(self._state.f_max_set),
                lookup=self._tables[0],
                rated=self._tables[1],
            )
            lo = np.ascontiguousarray(lo, dtype=float)
            hi = np.ascontiguousarray(hi, dtype=float)
            code = self._fn["set_limits"](self._ptr, lo.ctypes.data, hi.ctypes.data)
        if code:
            name = self._config.names[code - 1]
            raise OptionError(f"set_limits: {name}: the flight code refuses these limits")

    def set_limits_raw(self, f_min: ArrayLike | None, f_max: ArrayLike | None) -> int:
        """C ``prefix_set_limits`` with no check on the Python side (``None`` keeps a side).

        Returns
        -------
        int
            0, or 1 + the index of the first thruster whose limits the C code refused
            (nothing changes then).
        """
        args = [
            None if v is None else np.ascontiguousarray(np.asarray(v, dtype=float).reshape(-1))
            for v in (f_min, f_max)
        ]
        for a in args:
            if a is not None and a.shape != (self._config.n,):
                raise OptionError(f"set_limits_raw: expected {self._config.n} values")
        ptrs = [None if a is None else a.ctypes.data for a in args]
        with self._lock:
            return int(self._fn["set_limits"](self._ptr, *ptrs))

    def reset_limits(self) -> None:
        """Back to the layout's limits."""
        with self._lock:
            self._fn["reset_limits"](self._ptr)

    def set_previous(self, thrusts: ArrayLike | None) -> None:
        """Set (or clear) the previous command of the rate limit (C ``prefix_set_previous``).

        Raises
        ------
        OptionError
            Without a rate limit, or for anything but ``n`` finite thrusts.
        """
        if self._rate is None:
            raise OptionError("lp: no rate limit to start from; build it with max_rate and dt")
        with self._lock:
            self._rate.set_previous(self._config, thrusts)  # the library's check
            prev = self._rate.previous
            if prev is None:
                self._fn["set_previous"](self._ptr, None)
            else:
                prev = np.ascontiguousarray(prev, dtype=float)
                self._fn["set_previous"](self._ptr, prev.ctypes.data)

    # ------------------------------------------------------------------ calls
    def allocate_raw(self, wrench: ArrayLike) -> tuple[Status, FloatArray, int]:
        """One call of the C function with no check of the wrench on the Python side.

        For tests and studies of the C code itself: a NaN or infinite wrench goes to C
        as it is (and is answered ``failed`` with ``f_min``).

        Returns
        -------
        status : Status
        thrusts : ndarray, shape (n,)
        iterations : int
            Pivots used.

        Examples
        --------
        >>> import thrustalloc as ta
        >>> alloc = FlightAllocator(ta.load_config("paper16"))
        >>> status, thrusts, iterations = alloc.allocate_raw([float("nan")] * 6)
        >>> status.value, float(thrusts.max()), iterations
        ('failed', 0.0, 0)
        """
        w = np.ascontiguousarray(np.asarray(wrench, dtype=float).reshape(6))
        with self._lock:
            code = self._fn["allocate"](self._ptr, w.ctypes.data, self._out.ctypes.data)
            return STATUSES[code], self._out.copy(), int(self._state.iterations)

    def _message(self, status: Status, size: float, error: float) -> str:
        if status is Status.OPTIMAL:
            return ""
        if status is Status.FAILED:
            return (
                f"no answer passed the verdict within {self.max_iterations} pivots; "
                "the command is f_min"
            )
        note = f"weighted L1 wrench error {error:.6g} N"
        if size > self._huge:
            return (
                f"demand far outside the attainable set (largest component {size:.3g}, "
                f"more than {HUGE_FACTOR:g} times what the rated thrusts make in any "
                f"component): answered for its direction scaled to that size, {note}"
            )
        return f"demand outside the attainable set: {note}"

    def allocate(self, wrench: ArrayLike) -> Allocation:
        """Allocate one wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N) in C.

        Raises
        ------
        DemandError
            At once for anything but six real finite numbers (as the library).
        """
        t0 = perf_counter()
        w, size = wrench_and_size(wrench)
        with self._lock:
            code = self._fn["allocate"](self._ptr, w.ctypes.data, self._out.ctypes.data)
            thrusts = self._out.copy()
            iterations = int(self._state.iterations)
            error = float(self._state.error)
        status = STATUSES[code]
        return Allocation(
            thrusts,
            w,
            status,
            self.name,
            self._config,
            self._options,
            self.backend,
            perf_counter() - t0,
            iterations,
            self._message(status, size, error),
        )

    def allocate_batch(self, wrenches: ArrayLike) -> AllocationBatch:
        """Allocate each row of a (k, 6) array in turn, in one C loop.

        The answers are those of ``k`` calls of :meth:`allocate`.

        Raises
        ------
        DemandError
            As :meth:`Allocator.allocate_batch
            <thrustalloc.allocators.base.Allocator.allocate_batch>`.

        Examples
        --------
        >>> import thrustalloc as ta
        >>> alloc = FlightAllocator(ta.load_config("paper16"))
        >>> alloc.allocate_batch([[0, 0, 0, 0.01, 0, 0], [0, 0, 0, 1.0, 0, 0]]).counts()
        {'optimal': 1, 'saturated': 1, 'out_of_limits': 0, 'failed': 0}
        """
        t0 = perf_counter()
        W = np.ascontiguousarray(check_wrenches(wrenches))
        k = W.shape[0]
        thrusts = np.empty((k, self._config.n))
        codes = np.empty(k, dtype=np.intc)
        iterations = np.empty(k, dtype=np.intc)
        with self._lock:
            self._fn["allocate_many"](
                self._ptr,
                k,
                W.ctypes.data,
                thrusts.ctypes.data,
                codes.ctypes.data,
                iterations.ctypes.data,
            )
            f_min, f_max = self._arrays("f_min", "f_max")  # those of these rows
        failed = np.flatnonzero(codes == 2)
        messages = {int(i): self._message(Status.FAILED, 0.0, 0.0) for i in failed}
        return AllocationBatch(
            thrusts,
            W,
            _BATCH_CODE[codes],
            self.name,
            self._config,
            self._options,
            self.backend,
            perf_counter() - t0,
            iterations.astype(np.int64),
            messages,
            f_min=f_min,
            f_max=f_max,
        )

    def allocate_many(self, wrenches: ArrayLike) -> list[Allocation]:
        """The rows of :meth:`allocate_batch` as a list of :class:`Allocation` objects."""
        batch = self.allocate_batch(wrenches)
        return [batch[i] for i in range(len(batch))]

    # ------------------------------------------------------------------ copies
    def __reduce__(self) -> tuple[Any, ...]:
        with self._lock:  # one snapshot of the C state (plain numbers, no pointers)
            state = bytes(self._state)
        return (_rebuild, (self._config, dict(self._options), self.prefix, None, state))

    def _restore_state(self, state: bytes) -> None:
        """Take a copy's C state (:meth:`__reduce__`) whole: it answers as the original."""
        if len(state) != ctypes.sizeof(self._state):  # the same layout and options build it
            raise OptionError(f"lp flight: a copied state of {len(state)} bytes; build again")
        with self._lock:
            ctypes.memmove(self._ptr, state, len(state))

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self._options.items() if v is not None)
        return (
            f"FlightAllocator({self._config.n} thrusters, prefix={self.prefix!r}"
            f"{', ' if opts else ''}{opts})"
        )

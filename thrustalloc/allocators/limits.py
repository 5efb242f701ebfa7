r"""Per-cycle thrust limits: parsing, validation, the current limits and the rate limit.

An allocator starts with the layout's limits ``config.f_min``, ``config.f_max``.
:meth:`Allocator.set_limits <thrustalloc.allocators.base.Allocator.set_limits>`
replaces some or all of them for every following call, without rebuilding anything:

* a thruster with ``f_min = f_max = 0`` is *off*;
* a thruster with ``f_min = f_max = F_s > 0`` is *stuck on* at ``F_s``;
* otherwise ``0 <= f_min <= f_max <= rated f_max`` (the layout's ``config.f_max``):
  limits narrow the rated range, they never widen it; ``f_min`` may go below the
  layout's ``f_min`` (down to 0).

A rate limit (allocator options ``max_rate`` and ``dt``) keeps each thrust within
``max_rate * dt`` of the previous command:

.. math::

    \max(f_{min}, F_{prev} - r\,\Delta t) \le F \le \min(f_{max}, F_{prev} + r\,\Delta t)

clamped into ``[f_min, f_max]`` where the two ranges do not overlap: the limits are
hard, the rate is not (a thruster switched off goes to 0 N at once).

Nothing here knows about solvers; the allocators push the bounds to their prepared
problems.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError

__all__ = [
    "BoundedProblems",
    "CurrentLimits",
    "RateLimit",
    "limit_message",
    "parse_limits",
    "rate_limit",
]

FloatArray = NDArray[np.float64]


def _readonly(a: FloatArray) -> FloatArray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


def _one(config: ThrusterConfig, which: str, value: Any, current: FloatArray) -> FloatArray:
    """``current`` with the values given in ``value`` (array of shape (n,) or mapping)."""
    n = config.n
    out = np.array(current, dtype=float)
    if value is None:
        return out
    if isinstance(value, Mapping):
        if not value:
            return out
        try:
            idx = config.index(list(value))
        except ConfigError as exc:
            raise OptionError(f"set_limits: {which}: {exc}") from None
        for i, v in zip(idx, value.values()):
            out[i] = _number(config.names[i], which, v)
        return out
    if isinstance(value, (str, bytes)):
        raise OptionError(
            f"set_limits: {which}: expected {n} thrusts in N (one per thruster) or a "
            f"mapping by thruster name, found {value!r}"
        )
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(
            f"set_limits: {which}: expected {n} numbers (N) or a mapping by thruster "
            f"name, found {value!r}"
        ) from None
    if arr.shape != (n,):
        raise OptionError(
            f"set_limits: {which}: expected shape ({n},), one thrust per thruster "
            f"({config.names[0]}..{config.names[-1]}), or a mapping by name; found shape "
            f"{arr.shape}"
        )
    for i in np.flatnonzero(~np.isfinite(arr)):
        raise OptionError(
            f"set_limits: {config.names[i]}: {which} is {arr[i]}; give a finite thrust in N"
        )
    out[:] = arr
    return out


def _number(name: str, which: str, v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise OptionError(
            f"set_limits: {name}: {which} must be a number (N), found {v!r}"
        ) from None
    if not np.isfinite(f):
        raise OptionError(f"set_limits: {name}: {which} is {f}; give a finite thrust in N")
    return f


def parse_limits(
    config: ThrusterConfig,
    f_min: ArrayLike | Mapping[str | int, float] | None,
    f_max: ArrayLike | Mapping[str | int, float] | None,
    current_min: FloatArray,
    current_max: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """New limits from :meth:`set_limits` arguments, validated.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (names, rated ``f_max``).
    f_min, f_max : array_like of shape (n,), mapping or None
        New values; ``None`` keeps all, a mapping (name or 0-based index to N) keeps
        the thrusters it does not mention.
    current_min, current_max : ndarray, shape (n,)
        The limits in force.

    Returns
    -------
    f_min, f_max : ndarray, shape (n,)
        Fresh arrays.

    Raises
    ------
    OptionError
        Wrong shape or type, unknown thruster, a non-finite or negative limit,
        ``f_max < f_min``, or ``f_max`` above the thruster's rated ``f_max``; the
        message names the thruster and the fix.
    """
    lo = _one(config, "f_min", f_min, current_min)
    hi = _one(config, "f_max", f_max, current_max)
    names = config.names
    rated = config.f_max
    for i in np.flatnonzero((lo < 0) | (hi < 0)):
        which, v = ("f_min", lo[i]) if lo[i] < 0 else ("f_max", hi[i])
        raise OptionError(
            f"set_limits: {names[i]}: {which} = {v:g} N is negative; thrusters only push, "
            "use limits >= 0 (f_min = f_max = 0 switches a thruster off)"
        )
    for i in np.flatnonzero(hi > rated * (1 + LIMIT_RTOL)):
        raise OptionError(
            f"set_limits: {names[i]}: f_max = {hi[i]:g} N is above its rated "
            f"{rated[i]:g} N from the layout; limits can narrow the rated range, not widen it"
        )
    for i in np.flatnonzero(hi < lo):
        raise OptionError(
            f"set_limits: {names[i]}: f_max = {hi[i]:g} N is below f_min = {lo[i]:g} N; "
            "give f_max >= f_min (equal values hold the thrust fixed, 0 and 0 switch it off)"
        )
    return lo, hi


def limit_message(
    names: tuple[str, ...],
    f_min: FloatArray,
    f_max: FloatArray,
    thrusts: FloatArray,
    slack: FloatArray,
) -> str:
    """``""`` when every thrust is within ``[f_min - slack, f_max + slack]``, else a message.

    The message names each thrust outside its current limits.
    """
    low = thrusts < f_min - slack
    high = thrusts > f_max + slack
    if not (np.count_nonzero(low) or np.count_nonzero(high)):
        return ""
    parts = []
    for i in np.flatnonzero(low | high):
        if low[i]:
            parts.append(f"{names[i]} = {thrusts[i]:.6g} N < f_min {f_min[i]:g} N")
        else:
            parts.append(f"{names[i]} = {thrusts[i]:.6g} N > f_max {f_max[i]:g} N")
    return "thrust outside limits: " + "; ".join(parts)


class CurrentLimits:
    """The limits in force for one allocator (mutable; guarded by the allocator's lock).

    Attributes
    ----------
    f_min, f_max : ndarray, shape (n,)
        Current limits, N (read-only arrays, replaced as a whole on every change).
    lo, hi : ndarray, shape (n,)
        The same with the within-limits slack ``LIMIT_RTOL * rated f_max``.
    fixed : ndarray of bool, shape (n,)
        Thrusters whose thrust is fixed (``f_min == f_max``: off or stuck on).
    version : int
        Incremented on every change (so allocators can cache what depends on them).
    """

    def __init__(self, config: ThrusterConfig) -> None:
        self.config = config
        self._slack = LIMIT_RTOL * np.asarray(config.f_max, dtype=float)
        self.version = 0
        self._assign(np.asarray(config.f_min), np.asarray(config.f_max))
        self.version = 0

    def _assign(self, f_min: FloatArray, f_max: FloatArray) -> None:
        self.f_min = _readonly(f_min)
        self.f_max = _readonly(f_max)
        self.lo = self.f_min - self._slack
        self.hi = self.f_max + self._slack
        self.fixed = _readonly_bool(f_min == f_max)
        self.changed = bool(
            not np.array_equal(self.f_min, self.config.f_min)
            or not np.array_equal(self.f_max, self.config.f_max)
        )
        self.version += 1

    def update(self, f_min: Any = None, f_max: Any = None) -> None:
        """Validate and apply :meth:`set_limits` arguments (nothing changes on error)."""
        lo, hi = parse_limits(self.config, f_min, f_max, self.f_min, self.f_max)
        self._assign(lo, hi)

    def reset(self) -> None:
        """Back to the layout's limits."""
        self._assign(np.asarray(self.config.f_min), np.asarray(self.config.f_max))

    def message(self, thrusts: FloatArray) -> str:
        """``""`` when ``thrusts`` are within the current limits, else what is outside."""
        if np.count_nonzero(thrusts < self.lo) or np.count_nonzero(thrusts > self.hi):
            return limit_message(self.config.names, self.f_min, self.f_max, thrusts, self._slack)
        return ""


def _readonly_bool(a: NDArray[np.bool_]) -> NDArray[np.bool_]:
    out = np.array(a, dtype=bool)
    out.flags.writeable = False
    return out


class RateLimit:
    """A thrust rate limit: each thrust within ``step = max_rate * dt`` of the previous.

    Parameters
    ----------
    step : ndarray, shape (n,)
        Largest change per call, N (``inf`` where unlimited).
    """

    def __init__(self, step: FloatArray) -> None:
        self.step = step
        self.previous: FloatArray | None = None
        self._windowed = False

    def window(self, f_min: FloatArray, f_max: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Bounds for the next call: the rate window clamped into ``[f_min, f_max]``."""
        prev = self.previous
        if prev is None:
            return f_min, f_max
        lo = np.minimum(np.maximum(f_min, prev - self.step), f_max)
        hi = np.maximum(np.minimum(f_max, prev + self.step), f_min)
        return lo, hi

    def set_previous(self, config: ThrusterConfig, thrusts: ArrayLike | None) -> None:
        """Validate and store the previous command (``None`` clears it)."""
        if thrusts is None:
            self.previous = None
            return
        f = np.array(thrusts, dtype=float)
        if f.shape != (config.n,) or not np.all(np.isfinite(f)):
            raise OptionError(
                f"set_previous: expected {config.n} finite thrusts (N), found {thrusts!r}"
            )
        self.previous = f

    def run(self, alloc: Any, wrench: FloatArray) -> tuple[FloatArray, Any, int, str]:
        """One ``alloc._allocate(wrench)`` within the rate window; remembers the answer."""
        from thrustalloc.allocation import Status  # no cycle: allocation imports no allocator

        lim = alloc._limits
        if self.previous is None:
            if self._windowed:  # back to the plain limits
                alloc._window_changed(lim.f_min, lim.f_max)
                self._windowed = False
            thrusts, status, iterations, message = alloc._allocate(wrench)
        else:
            lo, hi = self.window(lim.f_min, lim.f_max)
            alloc._window_changed(lo, hi)
            self._windowed = True
            thrusts, status, iterations, message = alloc._allocate(wrench)
            if status is Status.OPTIMAL or status is Status.SATURATED:
                slack = lim._slack
                if np.count_nonzero(thrusts < lo - slack) or np.count_nonzero(
                    thrusts > hi + slack
                ):
                    status = Status.OUT_OF_LIMITS
                    message = self._breach(lim.config.names, thrusts, lo, hi, slack)
        if status is Status.OPTIMAL or status is Status.SATURATED:
            self.previous = np.array(thrusts)
        return thrusts, status, iterations, message

    def _breach(
        self,
        names: tuple[str, ...],
        thrusts: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        slack: FloatArray,
    ) -> str:
        prev = self.previous
        assert prev is not None
        bad = np.flatnonzero((thrusts < lo - slack) | (thrusts > hi + slack))
        parts = [
            f"{names[i]} = {thrusts[i]:.6g} N outside [{lo[i]:.6g}, {hi[i]:.6g}] N "
            f"(previous {prev[i]:.6g} N)"
            for i in bad
        ]
        return "thrust outside the rate window: " + "; ".join(parts)


def rate_limit(
    config: ThrusterConfig, max_rate: ArrayLike | None, dt: float | None, who: str
) -> tuple[RateLimit | None, Any, float | None]:
    """Validate the ``max_rate`` and ``dt`` options.

    Returns
    -------
    rate : RateLimit or None
        None when there is no rate limit.
    max_rate : float, tuple of float or None
        The option as stored on the allocator.
    dt : float or None
        The option as stored.

    Raises
    ------
    OptionError
        ``max_rate`` without ``dt`` or the reverse, a non-positive or NaN rate, a
        rate of the wrong shape, or a non-positive or non-finite ``dt``.
    """
    if max_rate is None and dt is None:
        return None, None, None
    if max_rate is None:
        raise OptionError(
            f"{who}: dt = {dt!r} given without max_rate; dt is the control period of the "
            "rate limit: give max_rate (N/s) too, or drop dt"
        )
    if dt is None:
        raise OptionError(
            f"{who}: max_rate given without dt; give the control period dt (s) with it, "
            "e.g. dt=0.1"
        )
    try:
        dt_f = float(dt)
    except (TypeError, ValueError):
        raise OptionError(f"{who}: dt must be a number of seconds, found {dt!r}") from None
    if not (np.isfinite(dt_f) and dt_f > 0):
        raise OptionError(f"{who}: dt must be a positive finite number of seconds, found {dt!r}")
    n = config.n
    try:
        r = np.asarray(max_rate, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(
            f"{who}: max_rate must be a number or {n} numbers (N/s), found {max_rate!r}"
        ) from None
    if r.ndim == 0:
        rate = np.full(n, float(r))
        stored: Any = float(r)
    elif r.shape == (n,):
        rate = np.array(r)
        stored = tuple(float(x) for x in r)
    else:
        raise OptionError(
            f"{who}: max_rate: expected a number or shape ({n},), found shape {r.shape}"
        )
    for i in np.flatnonzero(~(rate > 0)):  # catches NaN too
        raise OptionError(
            f"{who}: max_rate of {config.names[i]} is {rate[i]}; give a positive rate in "
            "N/s (inf for no limit)"
        )
    return RateLimit(rate * dt_f), stored, dt_f


class BoundedProblems:
    """The prepared problems of one allocator whose first ``n`` variables are thrusts.

    Thrust variables are scaled, ``u = F / scale`` (``scale`` = the rated ``f_max``);
    :meth:`push` hands new thrust limits to every problem as bounds on ``u``, keeping
    the bounds of any other variable (slacks) as prepared.
    """

    def __init__(self, scale: FloatArray) -> None:
        self.scale = np.array(scale, dtype=float)
        self.n = self.scale.size
        self._items: list[tuple[Any, FloatArray, FloatArray]] = []

    def add(self, prepared: Any) -> None:
        """Register a prepared problem (its current bounds are the templates)."""
        self._items.append((prepared, np.array(prepared.lb), np.array(prepared.ub)))

    def push(self, f_lo: FloatArray, f_hi: FloatArray) -> None:
        """Set the thrust bounds ``f_lo <= F <= f_hi`` (N) on every problem."""
        n = self.n
        lo = f_lo / self.scale
        hi = f_hi / self.scale
        for prepared, lb, ub in self._items:
            lb[:n] = lo
            ub[:n] = hi
            prepared.set_bounds(lb, ub)

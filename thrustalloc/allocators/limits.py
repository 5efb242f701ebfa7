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
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.numeric import number, real_array

__all__ = ["Limits", "RateLimit", "limit_tables", "parse_limits", "rate_limit"]

FloatArray = NDArray[np.float64]

_F64 = np.dtype(np.float64)
_RULE: dict[str, Any] = {}  # the compiled rule, once imported


class Limits(NamedTuple):
    """One whole set of thrust limits, N: replaced as one object, never in part.

    Examples
    --------
    >>> import numpy as np
    >>> lo, hi = Limits(np.zeros(2), np.full(2, 0.04))
    >>> float(hi[1])
    0.04
    """

    f_min: FloatArray
    f_max: FloatArray


def _one(
    config: ThrusterConfig,
    which: str,
    value: Any,
    current: FloatArray,
    lookup: Mapping[Any, int],
) -> FloatArray:
    """``current`` with the values given in ``value`` (array of shape (n,) or mapping)."""
    n = config.n
    if value is None:
        return current
    if isinstance(value, Mapping):
        out = current.copy()
        if not value:
            return out
        for key, v in value.items():
            i = lookup.get(key) if isinstance(key, str) else None
            if i is None:
                try:
                    (i,) = config.index([key])
                except ConfigError as exc:
                    raise OptionError(f"set_limits: {which}: {exc}") from None
            out[i] = _number(config.names[i], which, v)
        return out
    if isinstance(value, (str, bytes)):
        raise OptionError(
            f"set_limits: {which}: expected {n} thrusts in N (one per thruster) or a "
            f"mapping by thruster name, found {value!r}"
        )
    arr = real_array(value, f"set_limits: {which}", OptionError, allow_inf=True, allow_nan=True)
    if arr.shape != (n,):
        raise OptionError(
            f"set_limits: {which}: expected shape ({n},), one thrust per thruster "
            f"({config.names[0]}..{config.names[-1]}), or a mapping by name; found shape "
            f"{arr.shape}"
        )
    return arr


def _number(name: str, which: str, v: Any) -> float:
    # NaN and inf pass here: the one check of the limits names them
    return number(v, f"set_limits: {name}: {which}", OptionError, allow_inf=True, allow_nan=True)


def parse_limits(
    config: ThrusterConfig,
    f_min: ArrayLike | Mapping[str | int, float] | None,
    f_max: ArrayLike | Mapping[str | int, float] | None,
    current_min: FloatArray,
    current_max: FloatArray,
    *,
    lookup: Mapping[Any, int] | None = None,
    rated: FloatArray | None = None,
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
    lookup, rated : optional
        Caches: index by name, and ``config.f_max * (1 + LIMIT_RTOL)``.

    Returns
    -------
    f_min, f_max : ndarray, shape (n,)
        Arrays the caller may keep (``current_*`` itself when unchanged).

    Raises
    ------
    OptionError
        Wrong shape or type, unknown thruster, a non-finite or negative limit,
        ``f_max < f_min``, or ``f_max`` above the thruster's rated ``f_max``; the
        message names the thruster and the fix.
    """
    if lookup is None:
        lookup = {name: i for i, name in enumerate(config.names)}
    if rated is None:
        rated = config.f_max * (1 + LIMIT_RTOL)
    common = _common(f_min, current_min, lookup), _common(f_max, current_max, lookup)
    if common[0] is not None and common[1] is not None:
        lo, hi = common
        if _obeyed(lo, hi, rated):  # else the full path below, for its message
            return lo, hi
    lo = _one(config, "f_min", f_min, current_min, lookup)
    hi = _one(config, "f_max", f_max, current_max, lookup)
    # only the thrusters a mapping names can break a rule: the others keep limits in force
    touched = _touched(f_min, f_max, lookup)
    if touched is None:
        ok = _obeyed(lo, hi, rated)
    else:
        idx = list(touched)
        ok = _obeyed(lo[idx], hi[idx], rated[idx])
    if not ok:
        _explain(config, lo, hi)
    return lo, hi


def _common(value: Any, current: FloatArray, lookup: Mapping[Any, int]) -> FloatArray | None:
    """:func:`_one` for the common forms, at a fraction of its cost; None for the others.

    ``None``; a float64 array of shape (n,) (a read-only copy); a ``dict`` from thruster
    name to ``float`` (Python's own). What it returns is :func:`_one`'s answer for them.
    """
    if value is None:
        return current
    cls = value.__class__
    if cls is np.ndarray:
        if value.dtype is _F64 and value.shape == current.shape:
            return np.frombuffer(value.tobytes())  # what the caller's array holds now
        return None
    if cls is not dict:
        return None
    out = current.copy()
    for key, v in value.items():
        i = lookup.get(key) if key.__class__ is str else None
        if i is None or v.__class__ is not float:
            return None
        out[i] = v
    return out


def _obeyed(lo: FloatArray, hi: FloatArray, rated: FloatArray) -> bool:
    """Every rule in one test (NaN and inf fail it too); the details come from _explain.

    ``0 <= f_min <= f_max <= rated`` (``rated`` with its round-off slack), compiled:
    :func:`thrustalloc.allocators._limits_kernel.obeyed`.
    """
    rule = _RULE.get("obeyed")
    if rule is None:
        from thrustalloc.allocators._limits_kernel import obeyed as rule  # numba

        _RULE["obeyed"] = rule
    return bool(rule(lo, hi, rated))


def _touched(f_min: Any, f_max: Any, lookup: Mapping[Any, int]) -> set[int] | None:
    """Indices a pair of mappings (or None) names by thruster name; None for anything else.

    The limits they do not name are those in force, which met every rule already.
    """
    out: set[int] = set()
    for value in (f_min, f_max):
        if value is None:
            continue
        if not isinstance(value, Mapping):
            return None
        for key in value:
            i = lookup.get(key) if isinstance(key, str) else None
            if i is None:  # by index: checked in full
                return None
            out.add(i)
    return out


def _explain(config: ThrusterConfig, lo: FloatArray, hi: FloatArray) -> None:
    """Raise the OptionError for the first thruster whose limits break a rule."""
    names = config.names
    rated = config.f_max
    for which, arr in (("f_min", lo), ("f_max", hi)):
        for i in np.flatnonzero(~np.isfinite(arr)):
            raise OptionError(
                f"set_limits: {names[i]}: {which} is {arr[i]}; give a finite thrust in N"
            )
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
    raise OptionError("set_limits: invalid limits")  # not reached


def limit_tables(config: ThrusterConfig) -> tuple[dict[str, int], FloatArray]:
    """What :func:`parse_limits` looks up on every call: index by name, rated limit."""
    return {name: i for i, name in enumerate(config.names)}, config.f_max * (1 + LIMIT_RTOL)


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
        f = real_array(thrusts, "set_previous: thrusts (N)", OptionError)
        if f.shape != (config.n,):
            raise OptionError(
                f"set_previous: expected {config.n} finite thrusts (N), found {thrusts!r}"
            )
        self.previous = f

    def open(self, f_min: FloatArray, f_max: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """Before a call: the limits in force for it, or None when they stay as they are.

        ``f_min``, ``f_max`` are the limits set; the answer is the rate window inside
        them, or the limits set themselves after a windowed call when there is no
        previous command any more.
        """
        if self.previous is not None:
            self._windowed = True
            return self.window(f_min, f_max)
        if self._windowed:  # back to the limits set
            self._windowed = False
            return f_min, f_max
        return None

    def close(self, thrusts: FloatArray, status: Any) -> None:
        """After a call: an executable answer is the previous command of the next."""
        if status.value in ("optimal", "saturated"):
            self.previous = np.array(thrusts)

    def snapshot(self) -> tuple[FloatArray | None, bool]:
        """The per-call state a copy carries: the previous command, whether windowed."""
        prev = self.previous
        return (None if prev is None else np.array(prev)), self._windowed

    def restore(self, state: tuple[FloatArray | None, bool]) -> None:
        """Take the state of :meth:`snapshot` (of a rate limit with the same step)."""
        prev, windowed = state
        self.previous = None if prev is None else np.array(prev, dtype=float)
        self._windowed = bool(windowed)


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
    dt_f = number(dt, f"{who}: dt (s)", OptionError)
    if not dt_f > 0:
        raise OptionError(f"{who}: dt must be a positive finite number of seconds, found {dt!r}")
    n = config.n
    r = real_array(max_rate, f"{who}: max_rate (N/s)", OptionError, allow_inf=True)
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
    with np.errstate(over="ignore"):  # a step beyond the float range is no limit
        return RateLimit(rate * dt_f), stored, dt_f

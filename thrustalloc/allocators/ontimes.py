"""On-times of on/off thrusters: the answer types of the ``onoff`` allocator and its rules.

:class:`OnOffAllocation` is an :class:`~thrustalloc.allocation.Allocation` that also
carries the on-time of each thruster in the control period and the optimality gap the
allocator proved; ``OnOffBatch`` is the same for many demands. The option checks
of :class:`~thrustalloc.allocators.onoff.OnOffAllocator` and the rule every on-time it
answers keeps (:func:`ontime_violations`) are here too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation
from thrustalloc.allocators.batch import STATUS_CODES, AllocationBatch
from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.errors import OptionError
from thrustalloc.numeric import real_array

__all__ = [
    "MODES",
    "OnOffAllocation",
    "OnOffBatch",
    "check_min_on_time",
    "ontime_violations",
]

FloatArray = NDArray[np.float64]

#: The ``mode`` values of the ``onoff`` allocator: on-times in ``{0} U [min_on_time,
#: period]`` ("pulse"), or each valve open the whole period or shut ("bang").
MODES = ("pulse", "bang")


@dataclass(frozen=True, eq=False, init=False)
class OnOffAllocation(Allocation):
    """An :class:`~thrustalloc.allocation.Allocation` with on-times and the proved gap.

    Attributes
    ----------
    on_times : ndarray, shape (n,)
        How long each valve is open in the control period, s (read-only). ``thrusts``
        are the period-average thrusts ``f_max * on_times / period``.
    gap : float
        Relative optimality gap proved for the answer (``nan`` when none was proved,
        as for a ``failed`` answer); see the ``onoff`` allocator for its definition.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> alloc = ta.allocator("onoff", ta.load_config("paper16"), min_on_time=0.02)
    >>> a = alloc.allocate([0, 0, 0, 0.01, 0, 0])
    >>> a.status.value, bool(a.on_times[a.on_times > 0].min() >= 0.02), a.gap <= 1e-9
    ('optimal', True, True)
    """

    on_times: FloatArray = field(default=None, repr=False)  # type: ignore[assignment]
    gap: float = math.nan

    def __init__(self, *args: Any, on_times: ArrayLike, gap: float) -> None:
        super().__init__(*args)
        self.__dict__.update(on_times=locked(on_times), gap=float(gap))

    @classmethod
    def of(cls, a: Allocation, on_times: ArrayLike, gap: float) -> OnOffAllocation:
        """The allocation ``a`` with ``on_times`` (s) and ``gap``."""
        return cls(
            a.thrusts,
            a.requested,
            a.status,
            a.allocator,
            a.config,
            a.options,
            a.backend,
            a.solve_time,
            a.iterations,
            a.message,
            a.fallback_reason,
            on_times=on_times,
            gap=gap,
        )

    def __reduce__(self) -> tuple[Any, ...]:
        rebuild, args = super().__reduce__()[:2]
        return (_rebuild_allocation, (rebuild, args, self.on_times, self.gap))


def _rebuild_allocation(
    rebuild: Callable[..., Allocation], args: tuple[Any, ...], on_times: FloatArray, gap: float
) -> OnOffAllocation:
    """Unpickle an :class:`OnOffAllocation`: the base part as :class:`Allocation` does."""
    obj = object.__new__(OnOffAllocation)
    obj.__dict__.update(rebuild(*args).__dict__, on_times=locked(on_times), gap=float(gap))
    return obj


class OnOffBatch(AllocationBatch):
    """An :class:`~thrustalloc.allocators.batch.AllocationBatch` with on-times and gaps.

    Attributes
    ----------
    on_times : ndarray, shape (k, n)
        On-times of each row, s (read-only).
    gaps : ndarray, shape (k,)
        The proved gap of each row (read-only).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> alloc = ta.allocator("onoff", ta.load_config("paper16"))
    >>> batch = alloc.allocate_batch([[0, 0, 0, 0.01, 0, 0], [0, 0, 0, 0, 0.02, 0]])
    >>> batch.on_times.shape, batch[1].status.value, bool(batch.gaps.max() <= 1e-9)
    ((2, 16), 'optimal', True)
    """

    def __init__(self, *args: Any, on_times: ArrayLike, gaps: ArrayLike) -> None:
        super().__init__(*args)
        times = np.array(on_times, dtype=float)
        times.flags.writeable = False
        gap = np.array(gaps, dtype=float)
        gap.flags.writeable = False
        self.__dict__.update(on_times=times, gaps=gap)  # the base class has sealed it

    def __getitem__(self, i: int) -> OnOffAllocation:
        a = super().__getitem__(i)
        i = range(len(self))[i]
        return OnOffAllocation.of(a, self.on_times[i], float(self.gaps[i]))

    def __reduce__(self) -> tuple[Any, ...]:
        rebuild, args = super().__reduce__()[:2]
        return (_rebuild_batch, (rebuild, args, self.on_times, self.gaps))

    @classmethod
    def from_rows(
        cls,
        rows: list[OnOffAllocation],
        wrenches: FloatArray,
        alloc: Any,
        solve_time: float,
    ) -> OnOffBatch:
        """The batch of answers ``rows`` to ``wrenches`` from the allocator ``alloc``."""
        n = alloc.config.n
        k = len(rows)
        codes = np.array([STATUS_CODES.index(a.status) for a in rows], dtype=np.int8)
        return cls(
            np.array([a.thrusts for a in rows]).reshape(k, n),
            wrenches,
            codes,
            alloc.name,
            alloc.config,
            alloc.options,
            alloc.backend,
            solve_time,
            np.array([a.iterations for a in rows], dtype=np.int64),
            {i: a.message for i, a in enumerate(rows) if a.message},
            {i: a.backend for i, a in enumerate(rows) if a.backend != alloc.backend},
            None,
            alloc.f_min,
            alloc.f_max,
            on_times=np.array([a.on_times for a in rows]).reshape(k, n),
            gaps=np.array([a.gap for a in rows]),
        )


def _rebuild_batch(
    rebuild: Callable[..., AllocationBatch],
    args: tuple[Any, ...],
    on_times: FloatArray,
    gaps: FloatArray,
) -> OnOffBatch:
    """Unpickle an ``OnOffBatch``: the base part as ``AllocationBatch`` does."""
    obj = object.__new__(OnOffBatch)
    times, gap = np.array(on_times, dtype=float), np.array(gaps, dtype=float)
    times.flags.writeable = gap.flags.writeable = False
    obj.__dict__.update(rebuild(*args).__dict__, on_times=times, gaps=gap)
    return obj


def check_min_on_time(
    config: ThrusterConfig, value: Any, period: float, who: str
) -> tuple[FloatArray, float | tuple[float, ...]]:
    """The minimum on-time option: one number or one per thruster, in ``[0, period]`` s.

    Returns
    -------
    per_thruster : ndarray, shape (n,)
        Minimum on-time of each thruster, s.
    stored : float or tuple of float
        The option as the allocator keeps it.

    Raises
    ------
    OptionError
        Not numbers, wrong shape, negative, NaN or longer than the period.
    """
    n = config.n
    arr = real_array(value, f"{who}: min_on_time (s)", OptionError)
    if arr.ndim == 0:
        per, stored = np.full(n, float(arr)), float(arr)
    elif arr.shape == (n,):
        per, stored = arr, tuple(float(v) for v in arr)
    else:
        raise OptionError(
            f"{who}: min_on_time: expected a number or shape ({n},), found shape {arr.shape}"
        )
    for i in np.flatnonzero(~((per >= 0) & (per <= period))):
        raise OptionError(
            f"{who}: min_on_time of {config.names[i]} is {per[i]:g} s; give a time in "
            f"[0, period = {period:g}] s"
        )
    return per, stored


def ontime_violations(
    on_times: FloatArray,
    least: FloatArray,
    most: FloatArray,
    names: tuple[str, ...],
) -> str:
    """``""`` when every on-time is 0 or within ``[least_i, most_i]``, else each breach.

    Parameters
    ----------
    on_times : ndarray, shape (n,)
        On-times, s.
    least, most : ndarray, shape (n,)
        Shortest and longest on-time of a thruster that fires, s.
    names : tuple of str
        Thruster names, for the message.

    Examples
    --------
    >>> import numpy as np
    >>> ontime_violations(np.array([0.0, 0.01]), np.full(2, 0.02), np.full(2, 0.1), ("A", "B"))
    'on-time outside {0} U [min, max]: B = 0.01 s < 0.02 s'
    """
    bad = (on_times != 0) & ~((on_times >= least) & (on_times <= most))
    if not bad.any():
        return ""
    parts = []
    for i in np.flatnonzero(bad):
        t = on_times[i]
        limit = f"< {least[i]:g} s" if t < least[i] else f"> {most[i]:g} s"
        parts.append(f"{names[i]} = {t:.6g} s {limit}")
    return "on-time outside {0} U [min, max]: " + "; ".join(parts)

"""Allocators that answer with valve on-times, in the closed loop.

An allocator whose answers carry ``on_times`` (the ``onoff`` allocator's
``OnOffAllocation``) times the valves itself: the
loop fires each thruster at its full thrust for its on-time from the start of the
control period (no pulse modulator), as a valve driver would. Such an allocator plans
for a period of its own (its ``period`` option): it must be the scenario's control
period. :func:`with_control_period` gives it that period when no option sets one;
:func:`check_period` refuses a mismatch, with one line naming both.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocators.base import get_allocator_class
from thrustalloc.errors import OptionError

__all__ = ["check_period", "valve_on_times", "with_control_period"]

FloatArray = NDArray[np.float64]


def _mismatch(name: str, given: float, period: float) -> OptionError | None:
    if math.isclose(given, period, rel_tol=1e-9, abs_tol=0.0):
        return None
    return OptionError(
        f"{name}: period {given:g} s differs from the scenario's control period "
        f"{period:g} s; leave period out (it defaults to the control period) or give {period:g}"
    )


def with_control_period(
    names: Iterable[str], options: Mapping[str, Mapping[str, Any]], period: float
) -> dict[str, dict[str, Any]]:
    """The options of each allocator, with ``period`` set to ``period`` where it has one.

    Parameters
    ----------
    names : iterable of str
        The allocators to run.
    options : mapping of str to mapping
        Their checked options (as :func:`~thrustalloc.allocators.selection.options_for`
        gives them).
    period : float
        The scenario's control period, s.

    Returns
    -------
    dict of str to dict
        A copy; an allocator with a ``period`` option and none given gets ``period``.

    Raises
    ------
    OptionError
        A ``period`` given that is not the control period.

    Examples
    --------
    >>> with_control_period(["lp", "onoff"], {"lp": {}, "onoff": {}}, 0.05)
    {'lp': {}, 'onoff': {'period': 0.05}}
    """
    out = {}
    for name in names:
        opts = dict(options.get(name, {}))
        if "period" in get_allocator_class(name).option_names():
            if "period" in opts:
                err = _mismatch(name, float(opts["period"]), period)
                if err is not None:
                    raise err
            opts["period"] = period
        out[name] = opts
    return out


def check_period(alloc: Any, period: float) -> None:
    """Refuse an allocator that plans for another period than the control period.

    Raises
    ------
    OptionError
        ``alloc.period`` (when it has one) is not ``period``.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> check_period(ta.allocator("onoff", ta.load_config("paper16"), period=0.1), 0.05)
    Traceback (most recent call last):
    ...
    thrustalloc.errors.OptionError: onoff: period 0.1 s differs from the scenario's control \
period 0.05 s; leave period out (it defaults to the control period) or give 0.05
    """
    given = getattr(alloc, "period", None)
    if isinstance(given, float):
        err = _mismatch(getattr(alloc, "name", type(alloc).__name__), given, period)
        if err is not None:
            raise err


def valve_on_times(answer: Any, period: float) -> FloatArray | None:
    """The on-times an answer carries (s), checked; None for an answer without them.

    Raises
    ------
    OptionError
        On-times that are not one value per thruster in ``[0, period]``.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> cfg = ta.load_config("paper16")
    >>> a = ta.allocator("onoff", cfg).allocate([0, 0, 0, 0.01, 0, 0])
    >>> bool(valve_on_times(a, 0.1).max() >= 0.02), valve_on_times(a.thrusts, 0.1)
    (True, None)
    """
    on = getattr(answer, "on_times", None)
    if on is None:
        return None
    times = np.asarray(on, dtype=float)
    n = np.shape(getattr(answer, "thrusts", times))
    if times.shape != n or not np.all((times >= 0) & (times <= period)):
        raise OptionError(
            f"allocator answer: on_times must give {n[0] if n else 0} values in "
            f"[0, {period:g}] s, found {times.tolist()}"
        )
    return times

"""Pulse modulation: from thrusts to on-times of on/off thrusters.

A real thruster is a valve: it is open or shut, and it cannot stay open for less than
its minimum on-time (the minimum impulse bit). A controller running with period
``period`` turns the thrust ``F_i`` an allocator asks for into an on-time
``t_i = F_i / f_max_i * period`` within that period, so that the impulse delivered over
the period is the one asked for. :class:`PulseModulator` does this, per thruster, in one
of three modes:

``"plain"``
    ``t_i = F_i / f_max_i * period``; an on-time below the minimum on-time becomes 0.
``"schmitt"``
    As Basilisk's ``thrFiringSchmitt``: an on-time below the minimum on-time becomes
    the minimum on-time or 0 through a Schmitt trigger (hysteresis). With
    ``level = t_i / min_on_time``, the thruster fires a minimum pulse when
    ``level >= level_on``, stays off when ``level <= level_off``, and in between keeps
    what it did last cycle.
``"remainder"``
    As Basilisk's ``thrFiringRemainder``: an on-time below the minimum on-time is not
    fired but kept, and added to the next cycle's on-time, so that sub-minimum demands
    add up until they make a pulse. The impulse is kept, only delayed.

In every mode a thrust at or above ``f_max`` gives the whole period, a thrust at or below
zero gives zero: a valve can do no other.

Off-pulsing (``off_pulsing=True``, Basilisk's ``baseThrustState = 1``): the thrusters
are on by default and pulsed off. :meth:`PulseModulator.on_times` then takes each
thrust as the change from full thrust, ``F - f_max`` (zero asks for full thrust, ``-f_max``
for none), as Basilisk's ``thrForceMapping`` writes it with ``thrForceSign = -1``;
exactly as Basilisk's ``thrFiringRemainder`` and ``thrFiringSchmitt``, it adds ``f_max``
back, then applies the mode to the resulting on-time (a short on-time is held back or
triggered as in on-pulsing; the off-time is not limited).

Whether an allocation was within limits is the allocator's status to report, not the
modulator's.
"""

from __future__ import annotations

import threading
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import OptionError
from thrustalloc.numeric import number, real_array

__all__ = ["PULSE_MODES", "PulseModulator"]

FloatArray = NDArray[np.float64]

#: The modes :class:`PulseModulator` knows.
PULSE_MODES = ("schmitt", "remainder", "plain")

PulseMode = Literal["schmitt", "remainder", "plain"]


def _finite(value: Any, what: str) -> FloatArray:
    return real_array(value, what, OptionError)


def _scalar(value: Any, what: str) -> float:
    return number(value, what, OptionError)


class PulseModulator:
    """Turn the thrusts of each control period into on-times of on/off thrusters.

    Parameters
    ----------
    f_max : array_like, shape (n,)
        Thrust of each thruster when open, N (the layout's ``f_max``). A thruster with
        ``f_max = 0`` never fires.
    period : float
        Control period, s: the time the on-times of one call are spread over.
    min_on_time : float or array_like, shape (n,), default 0
        Minimum on-time of each thruster, s; ``0 <= min_on_time <= period``.
    mode : {"schmitt", "remainder", "plain"}, default "schmitt"
        How on-times below the minimum on-time are treated (see the module notes).
        With ``min_on_time = 0`` the three modes agree.
    level_on, level_off : float, default 0.75 and 0.25
        Schmitt trigger levels, as fractions of the minimum on-time (as Basilisk's
        ``thrFiringSchmitt``), ``0 <= level_off <= level_on <= 1``. Used by
        ``"schmitt"`` only.
    off_pulsing : bool, default False
        Thrusters on by default, pulsed off (module notes): :meth:`on_times` takes
        ``F - f_max``.

    Raises
    ------
    OptionError
        One line naming the option, the value found and the valid choices.

    Notes
    -----
    The modulator keeps state between calls (the Schmitt trigger's last state, the
    remainders); :meth:`reset` clears it. Use one modulator per control loop; calls from
    several threads are serialised by a lock, so the state stays whole (in the order the
    calls happen to come). It pickles with its state. Everything is checked and
    allocated here; :meth:`on_times` only checks the thrusts it is given.

    Differences from Basilisk's modules, on purpose: an on-time is never more than the
    period (Basilisk writes ``1.1 * period`` for a saturated thruster, so that it stays
    open until the next command; :mod:`thrustalloc.basilisk` does the same when it writes
    Basilisk's message), the period is given rather than measured between calls (so the
    first call already fires; Basilisk's modules write zeros on their first update), and
    on the first call in off-pulsing Basilisk opens every thruster for 2 s.

    Examples
    --------
    >>> pm = PulseModulator([0.04, 0.04], 0.1, min_on_time=0.02, mode="remainder")
    >>> pm.on_times([0.004, 0.03])  # 10 ms is below the minimum: kept for later
    array([0.   , 0.075])
    >>> pm.on_times([0.004, 0.03])  # 10 + 10 ms make a pulse
    array([0.02 , 0.075])

    Off-pulsing: full thrust unless told less.

    >>> off = PulseModulator([0.04, 0.04], 0.1, min_on_time=0.02, mode="remainder",
    ...                      off_pulsing=True)
    >>> off.on_times([0.0, -0.01])  # F - f_max: full thrust, and 0.03 N
    array([0.1  , 0.075])
    """

    def __init__(
        self,
        f_max: ArrayLike,
        period: float,
        *,
        min_on_time: float | ArrayLike = 0.0,
        mode: PulseMode = "schmitt",
        level_on: float = 0.75,
        level_off: float = 0.25,
        off_pulsing: bool = False,
    ) -> None:
        fmax = _finite(f_max, "f_max")
        if fmax.ndim != 1 or fmax.size == 0:
            raise OptionError(
                f"f_max: expected one maximum thrust per thruster, shape (n,), "
                f"found shape {fmax.shape}"
            )
        if np.any(fmax < 0.0):
            raise OptionError(f"f_max: expected values >= 0 N, found {fmax.min():g}")
        period_s = _scalar(period, "period")
        if not period_s > 0.0:
            raise OptionError(f"period: expected a time > 0 s, found {period_s:g}")
        t_min = _finite(min_on_time, "min_on_time")
        if t_min.ndim not in (0, 1) or (t_min.ndim == 1 and t_min.shape != fmax.shape):
            raise OptionError(
                f"min_on_time: expected one number or shape {fmax.shape}, "
                f"found shape {t_min.shape}"
            )
        if np.any(t_min < 0.0):
            raise OptionError(f"min_on_time: expected values >= 0 s, found {t_min.min():g}")
        if np.any(t_min > period_s):
            raise OptionError(
                f"min_on_time: {t_min.max():g} s is longer than the period {period_s:g} s; "
                f"expected 0 <= min_on_time <= period"
            )
        if mode not in PULSE_MODES:
            raise OptionError(
                f"mode: unknown pulse mode {mode!r}; valid choices: "
                + ", ".join(repr(m) for m in PULSE_MODES)
            )
        on = _scalar(level_on, "level_on")
        off = _scalar(level_off, "level_off")
        if not 0.0 <= off <= on <= 1.0:
            raise OptionError(
                f"level_on, level_off: expected 0 <= level_off <= level_on <= 1, "
                f"found level_on={on:g}, level_off={off:g}"
            )
        if not isinstance(off_pulsing, (bool, np.bool_)):
            raise OptionError(f"off_pulsing: expected true or false, found {off_pulsing!r}")
        n = fmax.size
        self._off_pulsing = bool(off_pulsing)
        self._f_max = fmax
        self._period = period_s
        self._min_on_time = np.broadcast_to(t_min, (n,)).copy()
        self._mode: PulseMode = mode
        self._level_on = on
        self._level_off = off
        # A thruster with f_max = 0 never fires: its thrust is scaled by 0.
        # period * 0 for a thruster that cannot fire; period * 1 is exact
        self._period_live = period_s * (fmax > 0.0)
        self._safe_f_max = np.where(fmax > 0.0, fmax, 1.0)
        self._neg_f_max = -fmax
        self._safe_min = np.where(self._min_on_time > 0.0, self._min_on_time, 1.0)
        self._firing = np.zeros(n, dtype=bool)
        self._remainder = np.zeros(n)  # in minimum on-times, as Basilisk stores it
        self._lock = threading.Lock()  # one call at a time updates the state
        for a in (
            self._f_max,
            self._min_on_time,
            self._period_live,
            self._safe_f_max,
            self._neg_f_max,
            self._safe_min,
        ):
            a.setflags(write=False)

    # -- read-only description -------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of thrusters."""
        return int(self._f_max.size)

    @property
    def f_max(self) -> FloatArray:
        """Thrust of each thruster when open, N (read-only)."""
        return self._f_max

    @property
    def period(self) -> float:
        """Control period, s."""
        return self._period

    @property
    def min_on_time(self) -> FloatArray:
        """Minimum on-time of each thruster, s (read-only, shape (n,))."""
        return self._min_on_time

    @property
    def mode(self) -> str:
        """The pulse mode: ``"schmitt"``, ``"remainder"`` or ``"plain"``."""
        return self._mode

    @property
    def off_pulsing(self) -> bool:
        """True when thrusters are on by default and :meth:`on_times` takes ``F - f_max``."""
        return self._off_pulsing

    @property
    def level_on(self) -> float:
        """Schmitt trigger on level, fraction of the minimum on-time."""
        return self._level_on

    @property
    def level_off(self) -> float:
        """Schmitt trigger off level, fraction of the minimum on-time."""
        return self._level_off

    @property
    def remainder(self) -> FloatArray:
        """On-time carried to the next call by ``"remainder"`` mode, s (a copy)."""
        with self._lock:
            return self._remainder * self._min_on_time

    @property
    def firing(self) -> NDArray[np.bool_]:
        """Last state of each Schmitt trigger, True if it fired (a copy)."""
        with self._lock:
            return self._firing.copy()

    # -- the per-cycle call -----------------------------------------------------------

    def reset(self) -> None:
        """Forget the state: triggers off, no remainders."""
        with self._lock:
            self._firing = np.zeros_like(self._firing)
            self._remainder = np.zeros_like(self._remainder)

    def on_times(self, thrusts: ArrayLike) -> FloatArray:
        """On-time of each thruster for one control period.

        Parameters
        ----------
        thrusts : array_like, shape (n,)
            Thrusts asked for this period, N (usually ``Allocation.thrusts``); with
            ``off_pulsing``, the change from full thrust, ``F - f_max``.

        Returns
        -------
        ndarray, shape (n,)
            On-times, s, each in ``[0, period]``; a new array on every call.

        Raises
        ------
        OptionError
            If the thrusts are not ``n`` finite numbers.
        """
        f = real_array(thrusts, "thrusts", OptionError)
        if f.shape != self._f_max.shape:
            raise OptionError(
                f"thrusts: expected shape {self._f_max.shape} (one per thruster), "
                f"found shape {f.shape}"
            )
        # Basilisk's order of operations (F / f_max * period), so that every threshold
        # decides as in Basilisk, to the bit; a thrust beyond f_max is f_max first (the
        # whole period either way, and F / f_max cannot overflow)
        if self._off_pulsing:
            t = np.minimum(f, 0.0)
            np.maximum(t, self._neg_f_max, out=t)
            t += self._f_max
        else:
            t = np.maximum(f, 0.0)
            np.minimum(t, self._f_max, out=t)
        t /= self._safe_f_max
        t *= self._period_live
        t_min = self._min_on_time
        with self._lock:
            if self._mode == "remainder":
                t += self._remainder * t_min
                below = t < t_min
                # divided only where below the minimum (elsewhere t / t_min may overflow)
                self._remainder = np.divide(t, self._safe_min, out=np.zeros_like(t), where=below)
                t[below] = 0.0
            elif self._mode == "schmitt":
                below = t < t_min
                if below.any():
                    level = np.divide(t, self._safe_min, out=np.zeros_like(t), where=below)
                    # level >= on: fire; level <= off: stop; in between: as last period
                    fire = (level >= self._level_on) | (self._firing & (level > self._level_off))
                    t = np.where(below, np.where(fire, t_min, 0.0), t)
                    self._firing = fire | ~below
                else:
                    self._firing[:] = True
            else:
                t[t < t_min] = 0.0
        np.minimum(t, self._period, out=t)
        return t

    def __getstate__(self) -> dict[str, Any]:
        with self._lock:
            state = self.__dict__.copy()
            state["_firing"] = self._firing.copy()
            state["_remainder"] = self._remainder.copy()
        del state["_lock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def mean_thrusts(self, on_times: ArrayLike) -> FloatArray:
        """The thrust, averaged over the period, that on-times deliver, N.

        Parameters
        ----------
        on_times : array_like, shape (n,)
            On-times, s (as :meth:`on_times` returns).

        Returns
        -------
        ndarray, shape (n,)
            ``f_max * min(on_time, period) / period``.
        """
        t = real_array(on_times, "on_times", OptionError)
        if t.shape != self._f_max.shape:
            raise OptionError(
                f"on_times: expected shape {self._f_max.shape}, found shape {t.shape}"
            )
        return self._f_max * np.clip(t, 0.0, self._period) / self._period

    def __repr__(self) -> str:
        t_min = self._min_on_time
        t_txt = f"{t_min[0]:g}" if np.all(t_min == t_min[0]) else "[...]"
        levels = (
            f", level_on={self._level_on:g}, level_off={self._level_off:g}"
            if self._mode == "schmitt"
            else ""
        )
        off = ", off_pulsing=True" if self._off_pulsing else ""
        return (
            f"PulseModulator(n={self.n}, period={self._period:g}, min_on_time={t_txt}, "
            f"mode={self._mode!r}{levels}{off})"
        )

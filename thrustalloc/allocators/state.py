"""The state an allocator builds on: its layout, the limits in force, its lock, sealing.

:class:`AllocatorState` is the base of :class:`~thrustalloc.allocators.base.Allocator`:
it holds the layout, the limits set (:meth:`~AllocatorState.set_limits`) and those in
force for the next call (the same, or a rate window inside them), the verdict that
judges every answer against them, the size beyond which a demand is *huge*, and the
lock that serialises calls. Once ``__init__`` has run, public attributes are sealed.
"""

from __future__ import annotations

import copy
import threading
from abc import ABC, ABCMeta
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL, Status
from thrustalloc.allocators.limits import Limits, RateLimit, limit_tables, parse_limits
from thrustalloc.allocators.verdict import Verdict
from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.errors import OptionError

__all__ = ["HUGE_FACTOR", "AllocatorState"]

FloatArray = NDArray[np.float64]

#: A demand with a component larger than ``HUGE_FACTOR`` times the largest one the
#: rated thrusts can make (``max_j sum_i |D_ji| f_max_i``) is *huge*: certainly out of
#: reach, and solved for its direction at that size.
HUGE_FACTOR = 10.0

_FAILED = Status.FAILED


class _Sealed(ABCMeta):
    """Seals an allocator once its ``__init__`` has run: public attributes are fixed."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        obj = super().__call__(*args, **kwargs)
        object.__setattr__(obj, "_sealed", True)
        return obj


class AllocatorState(ABC, metaclass=_Sealed):
    """Layout, limits and lock of an allocator (see :class:`~thrustalloc.Allocator`).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.

    Raises
    ------
    OptionError
        ``config`` is not a :class:`~thrustalloc.ThrusterConfig`.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> lp = ta.allocator("lp", ta.load_config("paper16"))
    >>> lp.set_limits(f_max={"T1": 0.02})
    >>> float(lp.f_max[0]), float(lp.limits[1][0])
    (0.02, 0.02)
    """

    #: Registered name of the allocator.
    name: ClassVar[str] = ""
    #: Private attributes of per-call state that copies carry (with the rate limit's).
    _cycle_state: ClassVar[tuple[str, ...]] = ()
    #: ``hot(w, out) -> (verdict, iterations)``: a compiled call for the limits in force
    #: that answers into ``_hot_out`` and runs the verdict's met test on it (verdict 1:
    #: met, status ``optimal``, from ``_hot_backend``, fixed thrusters at their value);
    #: otherwise the allocator's ``_after_hot(w, verdict, iterations)`` settles the call
    #: (verdict -1: the compiled call raised, the general path takes it). ``None`` (the
    #: default) where an allocator has no such call, or not for these limits: only set
    #: while no rate window needs the per-call steps of :meth:`_with_cycle_steps`.
    _hot: Any = None
    _hot_out: FloatArray
    _hot_backend: str = ""

    def __init__(self, config: ThrusterConfig) -> None:
        if not isinstance(config, ThrusterConfig):
            raise OptionError(
                f"{self.name}: config must be a ThrusterConfig, found {type(config).__name__}"
            )
        self._config = config
        # re-entrant: a batch holds it for all its rows, which take it again
        self._lock = threading.RLock()
        self._rate: RateLimit | None = None  # set by allocators with a max_rate option
        self._set_limit_arrays(config.f_min, config.f_max)
        # the limits set (set_limits), one object replaced whole; those in force
        # (self._now) differ only inside a rate window
        self._set: Limits = self._now

    def __setattr__(self, name: str, value: Any) -> None:
        if not name.startswith("_") and self.__dict__.get("_sealed", False):
            raise AttributeError(
                f"{type(self).__name__}.{name} cannot be set after construction; "
                "build a new allocator with the options you want"
            )
        object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ limits
    def _set_limit_arrays(self, f_min: ArrayLike, f_max: ArrayLike) -> None:
        """Install the limits in force: the one place they change.

        Sets the private read-only arrays behind :attr:`f_min` / :attr:`f_max` and a
        new verdict (:meth:`_make_verdict`), which holds the band of thrusts within
        them. Subclasses that prepared solver problems push the new bounds into them
        in :meth:`_limits_changed`.
        """
        f_min_now = locked(f_min)
        f_max_now = locked(f_max)
        verdict = self.__dict__.get("_verdict")
        verdict = (
            self._make_verdict_for(f_min_now, f_max_now)
            if verdict is None
            else verdict.with_limits(f_min_now, f_max_now)
        )
        fixed = f_min_now == f_max_now  # off or stuck on
        huge = self.__dict__.get("_huge")
        if huge is None:
            # demands with a component larger than this are certainly out of reach for
            # any limits within [0, rated f_max]: sum_i |D_ji| f_max_i bounds component j
            rated = np.abs(self._config.D) @ self._config.f_max
            huge = HUGE_FACTOR * float(rated.max())
        # one update of the private state (the sealed __setattr__ costs per attribute)
        self.__dict__.update(
            _f_min_now=f_min_now,
            _f_max_now=f_max_now,
            _now=Limits(f_min_now, f_max_now),  # what readers outside the lock see
            _verdict=verdict,
            _huge=huge,
            _size=0.0,  # max |C_j| of the demand being allocated (set under the lock)
            _any_fixed=b"\x01" in fixed.tobytes(),  # a bool array's bytes: cheaper than any()
            _fixed=fixed,
        )
        self._limits_changed()

    def _with_cycle_steps(self, w: FloatArray, size: float) -> Any:
        """The answer of ``_allocate_validated`` (the allocator's) with the per-call steps.

        Under the lock: the rate window opens before and takes the answer after; fixed
        thrusters are snapped to their value.
        """
        rate = self._rate
        if rate is not None:  # the rate window becomes the limits of this call
            bounds = rate.open(*self._set)
            if bounds is not None:
                self._set_limit_arrays(*bounds)
        try:
            answer = self._allocate_validated(w, size)
        except Exception as exc:  # whatever happens inside, a safe command
            answer = self._safe_command(exc)
        thrusts, status = answer[0], answer[1]
        if self._any_fixed:  # off or stuck thrusters: exactly their value
            self._snap(thrusts)
        if rate is not None:
            rate.close(thrusts, status)
        return answer

    def _safe_command(self, exc: Exception) -> Any:
        """The safe command ``f_min``, status ``failed``, for an error inside a call."""
        message = f"{type(exc).__name__}: {exc}"[:300] + "; the command is f_min"
        return np.array(self._f_min_now), _FAILED, -1, message, "", message

    def _snap(self, thrusts: FloatArray) -> None:
        """Put fixed thrusters exactly at their value, in place, when within round-off.

        Only thrusts within ``LIMIT_RTOL * f_max`` of the value are moved; anything
        farther is left as it is (the verdict has judged it already).
        """
        i = np.flatnonzero(self._fixed)
        value = self._f_min_now[i]
        t = thrusts[i]
        if not np.array_equal(t, value):
            close = np.abs(t - value) <= LIMIT_RTOL * self._config.f_max[i]
            thrusts[i[close]] = value[close]

    def _make_verdict_for(self, f_min: FloatArray, f_max: FloatArray) -> Verdict:
        """:meth:`_make_verdict` for limits not installed yet (the first ones)."""
        self.__dict__.update(_f_min_now=f_min, _f_max_now=f_max)
        return self._make_verdict()

    def _make_verdict(self) -> Verdict:
        """The verdict for the current limits (subclasses state their own tolerance)."""
        return Verdict(self._config, self._f_min_now, self._f_max_now)

    def _limits_changed(self) -> None:
        """Hook: the limits changed (prepared problems take the new bounds here)."""

    # -- per-cycle limits (thrustalloc.allocators.limits) -----------------------------
    @property
    def limits(self) -> Limits:
        """The limits set, ``(f_min, f_max)``, N (read-only arrays), as one whole set.

        The layout's until :meth:`set_limits` changes them. :attr:`f_min` and
        :attr:`f_max` are the same, except with a rate limit, where they are the
        bounds of the last call (the rate window inside these limits).
        """
        return self._set

    @property
    def in_force(self) -> Limits:
        """The limits in force, ``(f_min, f_max)``, N: :attr:`f_min` and :attr:`f_max` in one read.

        Read while another thread calls :meth:`set_limits`, both belong to the same set.

        Examples
        --------
        >>> import thrustalloc as ta
        >>> lp = ta.allocator("lp", ta.load_config("paper16"))
        >>> lp.set_limits(f_min={"T2": 0.01})
        >>> [float(v[1]) for v in lp.in_force]
        [0.01, 0.04]
        """
        return self._now

    def set_limits(self, f_min: Any = None, f_max: Any = None) -> None:
        """Change the thrust limits for every following call, without a rebuild.

        Parameters
        ----------
        f_min, f_max : array_like of shape (n,), mapping, or None
            New limits, N: one per thruster, or a mapping from thruster name (or
            0-based index) to N that leaves the others as they are; ``None`` keeps
            all. ``f_min = f_max = 0`` switches a thruster off, ``f_min = f_max = F_s``
            holds it stuck on at ``F_s``. Limits may narrow the layout's rated range
            ``[0, config.f_max]``, not widen it.

        Raises
        ------
        OptionError
            Wrong shape, unknown thruster, negative or non-finite limit,
            ``f_max < f_min`` or ``f_max`` above the rated one; nothing changes.
        """
        tables = self.__dict__.get("_limit_tables")
        if tables is None:
            tables = self._limit_tables = limit_tables(self._config)
        with self._lock:
            lo, hi = parse_limits(
                self._config,
                f_min,
                f_max,
                *self._set,
                lookup=tables[0],
                rated=tables[1],
            )
            self._install_limits(lo, hi)

    def reset_limits(self) -> None:
        """Back to the layout's limits ``config.f_min``, ``config.f_max``."""
        with self._lock:
            self._install_limits(self._config.f_min, self._config.f_max)

    def _install_limits(self, f_min: FloatArray, f_max: FloatArray) -> None:
        """Make ``f_min``, ``f_max`` the limits set and in force (under the lock)."""
        self._set_limit_arrays(f_min, f_max)
        d = self.__dict__  # one store: a reader sees the old set or the new
        d["_set"] = d["_now"]

    def set_previous(self, thrusts: ArrayLike | None) -> None:
        """Set (or clear, with ``None``) the previous command the rate limit starts from.

        By default it is the thrusts of the last ``optimal`` or ``saturated`` answer;
        set it when the thrusters really fired something else. With ``None`` the next
        call has no rate window (as the first call after construction).

        Raises
        ------
        OptionError
            The allocator has no rate limit, or ``thrusts`` is not ``n`` finite values.
        """
        rate = self._rate
        if rate is None:
            raise OptionError(
                f"{self.name}: no rate limit to start from; build it with max_rate and dt"
            )
        with self._lock:
            rate.set_previous(self._config, thrusts)

    # -- copies: one snapshot of everything a copy carries ---------------------------
    def _copy_state(self) -> dict[str, Any]:
        """The state a copy carries besides config and options (taken under the lock).

        ``limits``: the limits set (None when the layout's); ``now``: the limits in
        force when they differ (the last call's rate window); ``rate``: the rate
        limit's previous command; ``cycle``: the attributes named by ``_cycle_state``.
        """
        limits, now = self._set, self._now
        layout = np.array_equal(limits.f_min, self._config.f_min) and np.array_equal(
            limits.f_max, self._config.f_max
        )
        rate = self._rate
        return {
            "limits": None if layout else limits,
            "now": None if now is limits else now,
            "rate": None if rate is None else rate.snapshot(),
            "cycle": {k: copy.deepcopy(getattr(self, k)) for k in self._cycle_state},
        }

    def _restore_state(self, state: dict[str, Any]) -> None:
        """Take the state of :meth:`_copy_state` (an allocator built with the same options)."""
        limits = state.get("limits")
        if limits is not None:
            self.set_limits(*limits)  # validated as any limits
        with self._lock:
            rate, now = self._rate, state.get("now")
            if rate is not None and state.get("rate") is not None:
                rate.restore(state["rate"])
            if now is not None:
                self._set_limit_arrays(*now)
            for key, value in state.get("cycle", {}).items():
                if key in self._cycle_state:
                    setattr(self, key, copy.deepcopy(value))

    @property
    def config(self) -> ThrusterConfig:
        """The layout (read-only)."""
        return self._config

    @property
    def f_min(self) -> FloatArray:
        """Minimum thrust of each thruster now in force, N (read-only)."""
        return self._now.f_min

    @property
    def f_max(self) -> FloatArray:
        """Maximum thrust of each thruster now in force, N (read-only)."""
        return self._now.f_max

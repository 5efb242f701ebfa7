"""The allocator protocol and the registry of allocators by name."""

from __future__ import annotations

import inspect
import threading
from abc import ABC, ABCMeta, abstractmethod
from collections.abc import Mapping
from time import perf_counter
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL, Allocation, Status
from thrustalloc.allocators.batch import AllocationBatch, BatchRows, loop_batch, run_batch
from thrustalloc.allocators.limits import RateLimit, limit_tables, parse_limits
from thrustalloc.allocators.options import check_options
from thrustalloc.allocators.verdict import Verdict
from thrustalloc.config import ThrusterConfig, locked, wrench_and_size
from thrustalloc.errors import OptionError

__all__ = [
    "Allocator",
    "Answer",
    "allocator",
    "available_allocators",
    "get_allocator_class",
    "register",
]

_REGISTRY: dict[str, type[Allocator]] = {}

A = TypeVar("A", bound="type[Allocator]")

FloatArray = NDArray[np.float64]

#: A demand with a component larger than ``HUGE_FACTOR`` times the largest one the
#: rated thrusts can make (``max_j sum_i |D_ji| f_max_i``) is *huge*: certainly out of
#: reach, and solved for its direction at that size.
HUGE_FACTOR = 10.0

_FAILED = Status.FAILED

#: What :meth:`Allocator._allocate` returns: thrusts, status, iterations, message,
#: backend that answered ("" for closed forms), why earlier backends did not ("").
Answer = tuple[FloatArray, Status, int, str, str, str]


class _Sealed(ABCMeta):
    """Seals an allocator once its ``__init__`` has run: public attributes are fixed."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        obj = super().__call__(*args, **kwargs)
        object.__setattr__(obj, "_sealed", True)
        return obj


def _rebuild(
    cls: type[Allocator],
    config: ThrusterConfig,
    options: dict[str, Any],
    limits: tuple[FloatArray, FloatArray] | None,
) -> Allocator:
    """Unpickle an allocator: build it again from its config and options."""
    obj = cls(config, **options)
    if limits is not None:
        obj._restore_limits(*limits)
    return obj


def _plain(value: Any) -> Any:
    """An option value as a picklable object (read-only mappings become dicts)."""
    return dict(value) if isinstance(value, MappingProxyType) else value


class Allocator(ABC, metaclass=_Sealed):
    """Base class of every allocator.

    Subclasses take the layout and explicit keyword-only options in ``__init__``, store
    each option as an attribute of the same name, and do all precomputation there.
    :meth:`allocate` is the per-cycle hot path: it validates the wrench, calls
    :meth:`_allocate` under the allocator's lock and wraps the result; it rebuilds
    nothing.

    Once built, an allocator's public attributes cannot be set (``AttributeError``):
    nothing a caller writes changes its answers. Its mutable solver state is private
    and guarded by one lock per allocator, so one allocator may be shared by threads
    (calls are serialised). An allocator pickles and deep-copies by being built again
    from its config and options (solver state is never copied).

    The limits in force are :attr:`f_min` and :attr:`f_max` (initially the config's);
    every answer is judged against them by the allocator's
    :class:`~thrustalloc.allocators.verdict.Verdict`.
    """

    #: Registered name.
    name: ClassVar[str] = ""

    #: True for allocators whose answers promise to respect the limits (``lp``,
    #: ``qp``): they never return ``out_of_limits``, only a bounded command.
    claims_limits: ClassVar[bool] = False

    def __init__(self, config: ThrusterConfig) -> None:
        if not isinstance(config, ThrusterConfig):
            raise OptionError(
                f"{self.name}: config must be a ThrusterConfig, found {type(config).__name__}"
            )
        self._config = config
        self._options: Mapping[str, Any] | None = None
        self._lock = threading.Lock()
        self._rate: RateLimit | None = None  # set by allocators with a max_rate option
        self._set_limit_arrays(config.f_min, config.f_max)
        # the limits set (set_limits); those in force differ only inside a rate window
        self._f_min_set, self._f_max_set = self._f_min_now, self._f_max_now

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

        Sets the private read-only arrays behind :attr:`f_min` / :attr:`f_max`, the
        slack bounds ``_lo``/``_hi`` (``LIMIT_RTOL * f_max`` outside them) and a new
        verdict (:meth:`_make_verdict`). Subclasses that prepared solver problems
        push the new bounds into them in :meth:`_limits_changed`.
        """
        f_min_now = locked(f_min)
        f_max_now = locked(f_max)
        slack = LIMIT_RTOL * self._config.f_max  # of the rated thrust (an off thruster too)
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
            _lo=f_min_now - slack,
            _hi=f_max_now + slack,
            _verdict=verdict,
            _huge=huge,
            _size=0.0,  # max |C_j| of the demand being allocated (set under the lock)
            _any_fixed=bool(fixed.any()),
            _fixed=fixed,
        )
        self._limits_changed()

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

    def _restore_limits(self, f_min: FloatArray, f_max: FloatArray) -> None:
        """Re-install limits after unpickling, when they differ from the config's."""
        self.set_limits(f_min, f_max)

    # -- per-cycle limits (thrustalloc.allocators.limits) -----------------------------
    @property
    def limits(self) -> tuple[FloatArray, FloatArray]:
        """The limits set, ``(f_min, f_max)``, N (read-only arrays).

        The layout's until :meth:`set_limits` changes them. :attr:`f_min` and
        :attr:`f_max` are the same, except with a rate limit, where they are the
        bounds of the last call (the rate window inside these limits).
        """
        return self._f_min_set, self._f_max_set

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
                self._f_min_set,
                self._f_max_set,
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
        self._f_min_set, self._f_max_set = self._f_min_now, self._f_max_now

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

    @property
    def config(self) -> ThrusterConfig:
        """The layout (read-only)."""
        return self._config

    @property
    def f_min(self) -> FloatArray:
        """Minimum thrust of each thruster now in force, N (read-only)."""
        return self._f_min_now

    @property
    def f_max(self) -> FloatArray:
        """Maximum thrust of each thruster now in force, N (read-only)."""
        return self._f_max_now

    # ------------------------------------------------------------------ options
    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """Names of the keyword-only options of ``__init__``."""
        sig = inspect.signature(cls.__init__)
        return tuple(
            p.name for p in sig.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY
        )

    @property
    def options(self) -> Mapping[str, Any]:
        """The options this allocator was built with (read-only)."""
        if self._options is None:
            self._options = MappingProxyType({k: getattr(self, k) for k in self.option_names()})
        return self._options

    @property
    def backend(self) -> str:
        """Solver backend in use, ``""`` for closed-form allocators."""
        return ""

    def _limit_message(self, thrusts: FloatArray) -> str:
        """``""`` when every thrust is within the current limits, else each breach."""
        return self._verdict.limit_message(thrusts)

    # ------------------------------------------------------------------ hot path
    @abstractmethod
    def _allocate(self, wrench: FloatArray) -> Answer:
        """Return an :data:`Answer` for a validated wrench (called under the lock)."""

    def allocate(self, wrench: ArrayLike) -> Allocation:
        """Allocate one wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N).

        Raises
        ------
        DemandError
            (a ``ValueError``) at once for anything but six real finite numbers.
        """
        t0 = perf_counter()
        w, size = wrench_and_size(wrench)
        with self._lock:
            rate = self._rate
            if rate is not None:  # the rate window becomes the limits of this call
                rate.open(self)
            self._size = size
            try:
                if size <= self._huge:
                    thrusts, status, iterations, message, backend, why = self._allocate(w)
                else:  # beyond any attainable wrench: closed forms may overflow, quietly
                    with np.errstate(all="ignore"):
                        thrusts, status, iterations, message, backend, why = self._allocate(w)
            except Exception as exc:  # whatever happens inside, a safe command
                thrusts, status, iterations, backend = np.array(self._f_min_now), _FAILED, -1, ""
                message = why = f"{type(exc).__name__}: {exc}"[:300] + "; the command is f_min"
            if self._any_fixed:  # off or stuck thrusters: exactly their value
                self._snap(thrusts)
            if rate is not None:
                rate.close(thrusts, status)
        # positional: keyword passing costs a microsecond on this hot path
        return Allocation(
            thrusts,
            w,
            status,
            self.name,
            self._config,
            self.options,
            backend,
            perf_counter() - t0,
            iterations,
            message,
            why,
        )

    def allocate_batch(self, wrenches: ArrayLike) -> AllocationBatch:
        """Allocate each row of an array of shape (k, 6): one :class:`AllocationBatch`.

        The answers are those of ``k`` calls of :meth:`allocate` in turn, computed
        without a Python loop per wrench where the allocator offers it (see
        :mod:`thrustalloc.allocators.batch`).

        Raises
        ------
        DemandError
            For anything but a (k, 6) array of real finite numbers (each row is
            checked as :meth:`allocate` checks a wrench; the message names the row).
        """
        return run_batch(self, wrenches)

    def allocate_many(self, wrenches: ArrayLike) -> list[Allocation]:
        """The rows of :meth:`allocate_batch` as a list of :class:`Allocation` objects."""
        batch = self.allocate_batch(wrenches)
        return [batch[i] for i in range(len(batch))]

    def _allocate_batch(self, wrenches: FloatArray) -> BatchRows:
        """The rows' answers for validated wrenches (k, 6); takes the lock itself.

        The default runs the per-call path over the rows; allocators override it with
        a vectorised or compiled form giving the same answers.
        """
        return loop_batch(self, wrenches)

    # ------------------------------------------------------------------ copies
    def __reduce__(self) -> tuple[Any, ...]:
        options = {k: _plain(v) for k, v in self.options.items()}
        same = np.array_equal(self._f_min_set, self._config.f_min) and np.array_equal(
            self._f_max_set, self._config.f_max
        )
        limits = None if same else (self._f_min_set, self._f_max_set)
        return (_rebuild, (type(self), self._config, options, limits))

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{type(self).__name__}({self._config.n} thrusters{', ' if opts else ''}{opts})"


def register(cls: A) -> A:
    """Class decorator adding an allocator to the registry under ``cls.name``."""
    if not cls.name or cls.name in _REGISTRY:
        raise ValueError(f"allocator name {cls.name!r} is empty or already registered")
    _REGISTRY[cls.name] = cls
    return cls


def available_allocators() -> list[str]:
    """Registered allocator names, in registration order."""
    return list(_REGISTRY)


def get_allocator_class(name: str) -> type[Allocator]:
    """The allocator class registered as ``name``.

    Raises
    ------
    OptionError
        For an unknown name, listing the valid ones.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise OptionError(
            f"unknown allocator {name!r}; available: {', '.join(_REGISTRY)}"
        ) from None


def allocator(name: str, config: ThrusterConfig, **options: Any) -> Allocator:
    """Build the allocator registered as ``name`` for ``config``.

    Parameters
    ----------
    name : str
        One of :func:`available_allocators`.
    config : ThrusterConfig
        The layout.
    **options
        The allocator's keyword options (an unknown one raises ``OptionError``, also a
        ``TypeError``: :func:`~thrustalloc.allocators.options.check_options`).
    """
    cls = get_allocator_class(name)
    return cls(config, **check_options(cls, options))

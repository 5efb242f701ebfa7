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
from thrustalloc.allocators.verdict import Verdict
from thrustalloc.config import ThrusterConfig, locked, wrench_and_size
from thrustalloc.errors import DemandError, OptionError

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
        self._set_limit_arrays(config.f_min, config.f_max)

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
        self._f_min_now = locked(f_min)
        self._f_max_now = locked(f_max)
        slack = LIMIT_RTOL * self._f_max_now
        self._lo = self._f_min_now - slack
        self._hi = self._f_max_now + slack
        self._verdict = self._make_verdict()
        if not hasattr(self, "_huge"):
            # demands with a component larger than this are certainly out of reach for
            # any limits within [0, rated f_max]: sum_i |D_ji| f_max_i bounds component j
            rated = np.abs(self._config.D) @ self._config.f_max
            self._huge = HUGE_FACTOR * float(rated.max())
        self._size = 0.0  # max |C_j| of the demand being allocated (set under the lock)
        self._limits_changed()

    def _make_verdict(self) -> Verdict:
        """The verdict for the current limits (subclasses state their own tolerance)."""
        return Verdict(self._config, self._f_min_now, self._f_max_now)

    def _limits_changed(self) -> None:
        """Hook: the limits changed (prepared problems take the new bounds here)."""

    def _restore_limits(self, f_min: FloatArray, f_max: FloatArray) -> None:
        """Re-install limits after unpickling, when they differ from the config's."""
        self._set_limit_arrays(f_min, f_max)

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

    def allocate_many(self, wrenches: ArrayLike) -> list[Allocation]:
        """Allocate each row of an array of shape (k, 6).

        Raises
        ------
        DemandError
            For anything but a (k, 6) array of real finite numbers (each row is
            checked as :meth:`allocate` checks a wrench).
        """
        if isinstance(wrenches, np.ndarray) and not isinstance(wrenches, np.ma.MaskedArray):
            if wrenches.ndim != 2 or wrenches.shape[1] != 6:
                raise DemandError(f"wrenches: expected shape (k, 6), found {wrenches.shape}")
            rows: Any = wrenches
        elif isinstance(wrenches, (str, bytes, bytearray)) or not hasattr(wrenches, "__len__"):
            raise DemandError(
                "wrenches: expected shape (k, 6), a sequence of wrenches, found "
                f"{type(wrenches).__name__}"
            )
        else:
            rows = list(wrenches)  # type: ignore[call-overload]
        out = []
        for k, row in enumerate(rows):  # each row checked as allocate() checks a wrench
            try:
                out.append(self.allocate(row))
            except DemandError as exc:
                raise DemandError(f"wrenches: row {k + 1}: {exc}") from None
        return out

    # ------------------------------------------------------------------ copies
    def __reduce__(self) -> tuple[Any, ...]:
        options = {k: _plain(v) for k, v in self.options.items()}
        same = np.array_equal(self._f_min_now, self._config.f_min) and np.array_equal(
            self._f_max_now, self._config.f_max
        )
        limits = None if same else (self._f_min_now, self._f_max_now)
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
        The allocator's keyword options (an unknown one raises ``TypeError``).
    """
    return get_allocator_class(name)(config, **options)

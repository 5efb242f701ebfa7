"""The allocator protocol and the registry of allocators by name."""

from __future__ import annotations

import inspect
import threading
from abc import ABC, abstractmethod
from collections.abc import Mapping
from time import perf_counter
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation, Status
from thrustalloc.allocators.limits import CurrentLimits, RateLimit
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import DemandError, OptionError

__all__ = ["Allocator", "allocator", "available_allocators", "get_allocator_class", "register"]

_REGISTRY: dict[str, type[Allocator]] = {}

A = TypeVar("A", bound="type[Allocator]")


class Allocator(ABC):
    """Base class of every allocator.

    Subclasses take the layout and explicit keyword-only options in ``__init__``, store
    each option as an attribute of the same name, and do all precomputation there.
    :meth:`allocate` is the per-cycle hot path: it validates the wrench, calls
    :meth:`_allocate` and wraps the result; it rebuilds nothing.
    """

    #: Registered name.
    name: ClassVar[str] = ""

    def __init__(self, config: ThrusterConfig) -> None:
        if not isinstance(config, ThrusterConfig):
            raise OptionError(
                f"{self.name}: config must be a ThrusterConfig, found {type(config).__name__}"
            )
        self.config = config
        self._options: Mapping[str, Any] | None = None
        self._limits = CurrentLimits(config)
        self._rate: RateLimit | None = None  # set by allocators with a max_rate option
        self._lock = threading.RLock()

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

    def _limit_message(self, thrusts: NDArray[np.float64]) -> str:
        """``""`` when every thrust is within the current limits, else what breaks them."""
        return self._limits.message(thrusts)

    # -- per-cycle limits (thrustalloc.allocators.limits) ---------------------------------
    @property
    def limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The limits in force, ``(f_min, f_max)``, N (read-only arrays)."""
        lim = self._limits
        return lim.f_min, lim.f_max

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
        with self._lock:
            self._limits.update(f_min, f_max)
            self._limits_changed()

    def reset_limits(self) -> None:
        """Back to the layout's limits ``config.f_min``, ``config.f_max``."""
        with self._lock:
            self._limits.reset()
            self._limits_changed()

    def _limits_changed(self) -> None:
        """Hook run (under the lock) after the limits changed; default: nothing to do."""
        return None

    def _window_changed(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> None:
        """Hook: the rate window makes ``[lo, hi]`` the bounds of the next call."""
        return None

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
            rate.set_previous(self.config, thrusts)

    @abstractmethod
    def _allocate(
        self, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        """Return ``(thrusts, status, iterations, message)`` for a validated wrench."""

    def allocate(self, wrench: ArrayLike) -> Allocation:
        """Allocate one wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N).

        Raises
        ------
        DemandError
            (a ``ValueError``) at once for a wrench of the wrong shape or with NaN/inf.
        """
        t0 = perf_counter()
        w = self.config.check_wrench(wrench)
        with self._lock:
            rate = self._rate
            if rate is None:
                thrusts, status, iterations, message = self._allocate(w)
            else:
                thrusts, status, iterations, message = rate.run(self, w)
        # positional: keyword passing costs a microsecond on this hot path
        return Allocation(
            thrusts,
            w,
            status,
            self.name,
            self.config,
            self.options,
            self.backend,
            perf_counter() - t0,
            iterations,
            message,
        )

    def allocate_many(self, wrenches: ArrayLike) -> list[Allocation]:
        """Allocate each row of an array of shape (k, 6)."""
        w = np.asarray(wrenches, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6:
            raise DemandError(f"wrenches: expected shape (k, 6), found {w.shape}")
        return [self.allocate(row) for row in w]

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{type(self).__name__}({self.config.n} thrusters{', ' if opts else ''}{opts})"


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

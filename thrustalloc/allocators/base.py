"""The allocator protocol and the registry of allocators by name."""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Mapping
from time import perf_counter
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL, Allocation, Status, limit_violations
from thrustalloc.allocators.batch import AllocationBatch, loop_batch, run_batch
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError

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
        slack = LIMIT_RTOL * config.f_max
        self._lo = config.f_min - slack
        self._hi = config.f_max + slack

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
        """``""`` when every thrust is within limits, else a message naming each breach."""
        if np.count_nonzero(thrusts < self._lo) or np.count_nonzero(thrusts > self._hi):
            return limit_violations(self.config, thrusts)
        return ""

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
        thrusts, status, iterations, message = self._allocate(w)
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

    def allocate_batch(self, wrenches: ArrayLike) -> AllocationBatch:
        """Allocate each row of an array of shape (k, 6): one :class:`AllocationBatch`.

        The answers are those of ``k`` calls of :meth:`allocate` in turn, computed
        without a Python loop per wrench where the allocator offers it (see
        :mod:`thrustalloc.allocators.batch`).

        Raises
        ------
        DemandError
            At once for an array of the wrong shape or a row with NaN/inf.
        """
        return run_batch(self, wrenches)

    def _allocate_batch(
        self, wrenches: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.int64], dict[int, str]]:
        """``(thrusts, status codes, iterations, messages by row)`` for validated rows.

        The default loops over :meth:`_allocate`; allocators override it with a
        vectorised or compiled form giving the same answers.
        """
        return loop_batch(self, wrenches)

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

"""The allocator protocol and the registry of allocators by name."""

from __future__ import annotations

import inspect
import warnings
from abc import abstractmethod
from collections.abc import Mapping
from time import perf_counter
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation, Status, allocation_from
from thrustalloc.allocators.batch import AllocationBatch, BatchRows, check_wrenches
from thrustalloc.allocators.options import check_options
from thrustalloc.allocators.rows import call_rows, loop_rows
from thrustalloc.allocators.state import HUGE_FACTOR, AllocatorState
from thrustalloc.config import ThrusterConfig, wrench_and_size
from thrustalloc.errors import OptionError

__all__ = [
    "HUGE_FACTOR",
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

_FAILED = Status.FAILED
_SATURATED = Status.SATURATED
_NO_CERT = (float("nan"), float("nan"))
_NAN = float("nan")
_OPTIMAL = Status.OPTIMAL

#: What :meth:`Allocator._allocate` returns: thrusts, status, iterations, message,
#: backend that answered ("" for closed forms), why earlier backends did not ("").
Answer = tuple[FloatArray, Status, int, str, str, str]


def _rebuild(
    cls: type[Allocator],
    config: ThrusterConfig,
    options: dict[str, Any],
    limits: tuple[FloatArray, FloatArray] | None,
    state: dict[str, Any] | None = None,
) -> Allocator:
    """Unpickle an allocator: build it again from its config and options, then its state."""
    obj = cls(config, **options)
    if state is not None:
        obj._restore_state(state)
    elif limits is not None:
        obj.set_limits(*limits)
    return obj


def _plain(value: Any) -> Any:
    """An option value as a picklable object (read-only mappings become dicts)."""
    return dict(value) if isinstance(value, MappingProxyType) else value


class Allocator(AllocatorState):
    """Base class of every allocator.

    Subclasses take the layout and explicit keyword-only options in ``__init__``, store
    each option as an attribute of the same name, and do all precomputation there.
    :meth:`allocate` is the per-cycle hot path: it validates the wrench, calls
    ``_allocate`` under the allocator's lock and wraps the result; it rebuilds
    nothing.

    Once built, an allocator's public attributes cannot be set (``AttributeError``):
    nothing a caller writes changes its answers. Its mutable solver state is private
    and guarded by one lock per allocator, so one allocator may be shared by threads
    (calls are serialised). An allocator pickles and copies by being built again from
    its config and options, then given, from one snapshot, the limits set and in force
    and its per-call state (the rate limit's previous command): the copy answers as
    the original would (solver warm starts are not copied; they change no answer).

    The limits in force are ``f_min`` and ``f_max`` (initially the config's);
    every answer is judged against them by the allocator's
    ``Verdict`` (the limits, the lock and the
    sealing are ``AllocatorState``'s).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> lp = ta.allocator("lp", ta.load_config("paper16"))
    >>> lp.allocate([0, 0, 0, 0.01, 0.01, 0.02]).status
    <Status.OPTIMAL: 'optimal'>
    """

    #: True for allocators whose answers promise to respect the limits (``lp``,
    #: ``qp``): they never return ``out_of_limits``, only a bounded command.
    claims_limits: ClassVar[bool] = False

    #: Former option names still taken by ``__init__`` (with a ``DeprecationWarning``),
    #: each to its new name; they are not in :meth:`option_names`.
    renamed_options: ClassVar[Mapping[str, str]] = MappingProxyType({})

    #: ``(error_bound, error_gap)`` of the last saturated answer (set with it).
    _cert: tuple[float, float] = _NO_CERT

    def __init__(self, config: ThrusterConfig) -> None:
        super().__init__(config)
        self._options: Mapping[str, Any] | None = None

    # ------------------------------------------------------------------ options
    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """Names of the keyword-only options of ``__init__`` (not the renamed ones)."""
        sig = inspect.signature(cls.__init__)
        return tuple(
            p.name
            for p in sig.parameters.values()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in cls.renamed_options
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
            hot = self._hot
            if hot is not None and size <= self._huge:
                # the control-loop case: one compiled call that also ran the verdict's
                # own met test on its answer (see _hot)
                try:
                    verdict, iterations = hot(w, self._hot_out)
                except Exception:  # the compiled call's own error: the general path
                    verdict, iterations = -1, 0
                if verdict == 1:
                    return allocation_from(
                        self._hot_out.tobytes(),
                        w,
                        _OPTIMAL,
                        self.name,
                        self._config,
                        self._options or self.options,
                        self._hot_backend,
                        perf_counter() - t0,
                        iterations,
                        "",
                        "",
                        _NAN,
                        _NAN,
                    )
                if verdict < 0:
                    answer = self._with_cycle_steps(w, size)
                else:
                    self.__dict__["_size"] = size
                    try:
                        answer = self._after_hot(w, verdict, iterations)
                    except Exception as exc:  # whatever happens inside, a safe command
                        answer = self._safe_command(exc)
                    if self._any_fixed:  # the compiled call put them at their value
                        self._snap(answer[0])
            else:
                answer = self._with_cycle_steps(w, size)
            thrusts, status, iterations, message, backend, why = answer
            x = thrusts.tobytes()  # under the lock: the thrusts may be a solver's buffer
            bound, gap = self._cert if status is _SATURATED else _NO_CERT
        # positional: keyword passing costs a microsecond on this hot path
        return allocation_from(
            x,
            w,
            status,
            self.name,
            self._config,
            self._options or self.options,
            backend,
            perf_counter() - t0,
            iterations,
            message,
            why,
            bound,
            gap,
        )

    def _allocate_validated(self, w: FloatArray, size: float) -> Answer:
        """``_allocate`` for a validated wrench whose largest component is ``size``.

        Called under the lock, by :meth:`allocate` and for each row a batch answers one
        by one: the one place a huge demand is told apart.
        """
        self.__dict__["_size"] = size  # not through the sealing __setattr__: hot path
        if size <= self._huge:
            return self._allocate(w)
        with np.errstate(all="ignore"):  # beyond any attainable wrench: closed forms may overflow
            return self._allocate(w)

    def allocate_batch(self, wrenches: ArrayLike) -> AllocationBatch:
        """Allocate each row of an array of shape (k, 6): one ``AllocationBatch``.

        The answers are those of ``k`` calls of :meth:`allocate` in turn, computed
        without a Python loop per wrench where the allocator offers it (see
        ``thrustalloc.allocators.batch``).

        Raises
        ------
        DemandError
            For anything but a (k, 6) array of real finite numbers (each row is
            checked as :meth:`allocate` checks a wrench; the message names the row).
        """
        t0 = perf_counter()
        W = check_wrenches(wrenches)
        with self._lock:  # one whole set of limits for every row (the lock is re-entrant)
            if self._rate is not None or self._any_fixed:  # per-call state: allocate() per row
                rows = call_rows(self, W)
            else:
                rows = self._allocate_batch(W)
            f_min, f_max = self.in_force
        return AllocationBatch(
            rows.thrusts,
            W,
            rows.codes,
            self.name,
            self.config,
            self.options,
            self.backend,
            perf_counter() - t0,
            rows.iterations,
            rows.messages,
            rows.backends,
            rows.lazy,
            f_min,
            f_max,
            rows.error_bound,
            rows.error_gap,
        )

    def allocate_many(self, wrenches: ArrayLike) -> list[Allocation]:
        """The rows of :meth:`allocate_batch` as a list of :class:`Allocation` objects.

        .. deprecated::
            Use ``list(alloc.allocate_batch(wrenches))``; ``allocate_many`` goes in the
            next release.
        """
        warnings.warn(
            "allocate_many is deprecated and goes in the next release; use "
            "allocate_batch(wrenches) (list(...) of it gives the Allocation objects)",
            DeprecationWarning,
            stacklevel=2,
        )
        return list(self.allocate_batch(wrenches))

    def _allocate_batch(self, wrenches: FloatArray) -> BatchRows:
        """The rows' answers for validated wrenches (k, 6), called under the lock.

        The default runs the per-call path over the rows; allocators override it with
        a vectorised or compiled form giving the same answers (the batch driver,
        :mod:`thrustalloc.allocators.rows`, judges them).
        """
        return loop_rows(self._config.n, wrenches, self._answer_rows)

    def _answer_rows(self, W: FloatArray, rows: np.ndarray, out: BatchRows) -> None:
        """Answer ``rows`` of ``W`` one by one by the per-call path, into ``out`` (locks)."""
        if not len(rows):
            return
        default = self.backend
        with self._lock:
            for i in rows:
                w = W[i]
                x, status, it, message, backend = self._allocate_validated(
                    w, float(np.abs(w).max())
                )[:5]
                cert = self._cert if status is _SATURATED else _NO_CERT
                out.set_row(int(i), x, status, it, message, backend, default, cert)

    # ------------------------------------------------------------------ copies
    def __reduce__(self) -> tuple[Any, ...]:
        options = {k: _plain(v) for k, v in self.options.items()}
        with self._lock:  # one snapshot: limits set, limits in force, per-call state
            state = self._copy_state()
        return (_rebuild, (type(self), self._config, options, state["limits"], state))

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{type(self).__name__}({self._config.n} thrusters{', ' if opts else ''}{opts})"


def register(cls: A) -> A:
    """Class decorator adding an allocator to the registry under ``cls.name``.

    Examples
    --------
    >>> from thrustalloc.allocators import LpAllocator, register
    >>> try:  # a name is registered once
    ...     register(LpAllocator)
    ... except ValueError as exc:
    ...     print(exc)
    allocator name 'lp' is empty or already registered
    """
    if not cls.name or cls.name in _REGISTRY:
        raise ValueError(f"allocator name {cls.name!r} is empty or already registered")
    _REGISTRY[cls.name] = cls
    return cls


def available_allocators() -> list[str]:
    """Registered allocator names, in registration order.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> ta.available_allocators()[:3]
    ['pinv', 'lp', 'qp']
    """
    return list(_REGISTRY)


def get_allocator_class(name: str) -> type[Allocator]:
    """The allocator class registered as ``name``.

    Raises
    ------
    OptionError
        For an unknown name, listing the valid ones.

    Examples
    --------
    >>> from thrustalloc.allocators import get_allocator_class
    >>> get_allocator_class("lp").__name__
    'LpAllocator'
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
        ``TypeError``: ``check_options``).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> lp = ta.allocator("lp", config)
    >>> lp.allocate([0, 0, 0, 0.01, 0, 0]).thrusts[:3].tolist()
    [0.005, 0.005, 0.0]
    """
    cls = get_allocator_class(name)
    return cls(config, **check_options(cls, options))

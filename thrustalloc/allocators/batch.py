"""Many wrenches at once: the result types ``AllocationBatch`` and :class:`BatchRows`.

``alloc.allocate_batch(wrenches)`` takes an array of shape ``(k, 6)`` and returns one
``AllocationBatch`` of arrays. The answers are those of ``k`` calls of
``allocate()`` in turn (same thrusts, statuses and fuel; an allocator with a warm
start carries it from one row to the next, as in a loop), computed without a Python
loop per wrench where the allocator offers it: the ``lp`` allocator runs the compiled
call of ``allocate()`` (solve and checks) over the rows in one compiled loop,
``pinv`` and ``nullspace`` are BLAS products with the verdict's row tests in one
compiled pass, ``qp`` runs its solver over the rows with the per-row Python work
taken out. Any other allocator is
served by a loop over its own per-call method, with the same result type (the batch
driver is :mod:`thrustalloc.allocators.rows`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import ACTIVE_RTOL, Allocation, Status, limit_violations
from thrustalloc.allocators.products import rows_times
from thrustalloc.config import WRENCH_LABELS, ThrusterConfig, wrench_and_size
from thrustalloc.diagnostics import cdop
from thrustalloc.errors import DemandError

__all__ = ["STATUS_CODES", "AllocationBatch", "BatchRows", "check_wrenches"]

FloatArray = NDArray[np.float64]

#: Status of each code of :attr:`AllocationBatch.codes`.
STATUS_CODES: tuple[Status, ...] = (
    Status.OPTIMAL,
    Status.SATURATED,
    Status.OUT_OF_LIMITS,
    Status.FAILED,
)
_CODE = {s: i for i, s in enumerate(STATUS_CODES)}
_NAMES = np.array([s.value for s in STATUS_CODES])
OPTIMAL, SATURATED, OUT_OF_LIMITS, FAILED = range(4)


def _locked(a: Any, dtype: Any = float) -> np.ndarray:
    """``a`` made read-only: taken over when it is an array of ``dtype``, else copied.

    The batch owns the arrays it is given (the batch driver builds them for it).
    """
    if not (isinstance(a, np.ndarray) and a.dtype == dtype):
        a = np.array(a, dtype=dtype)
    a.flags.writeable = False
    return a


class AllocationBatch:
    """The answers to ``k`` wrenches: one array per quantity, row ``i`` for wrench ``i``.

    Attributes
    ----------
    thrusts : ndarray, shape (k, n)
        Commanded thrusts, N.
    requested : ndarray, shape (k, 6)
        The demands.
    codes : ndarray of int8, shape (k,)
        Status codes, indices into :data:`STATUS_CODES`.
    status : ndarray of str, shape (k,)
        Status values (``"optimal"``, ``"saturated"``, ``"out_of_limits"``,
        ``"failed"``); ``batch.status == "optimal"`` is a boolean mask.
    iterations : ndarray of int, shape (k,)
        Solver iterations per row (-1 when not applicable).
    allocator, backend : str
        Who answered.
    config : ThrusterConfig
        The layout.
    options : Mapping
        The allocator's options.
    solve_time : float
        Wall-clock seconds of the whole batch call.
    f_min, f_max : ndarray, shape (n,)
        The limits in force for this batch.
    error_bound, error_gap : ndarray, shape (k,)
        A saturated row's certificate, as ``allocate()`` gives it: the proved lower
        bound on the least weighted error and the row's error above it, N; NaN where
        the row is not saturated.

    Notes
    -----
    ``achieved``, ``residual``, ``fuel``, ``active``, ``valid`` and ``cdop`` are
    computed on first access (``cdop`` once per distinct active set). Every array is
    read-only and no attribute can be set once built (``AttributeError``): a batch
    reports what was answered. Batches pickle (arrays stay read-only). ``batch[i]`` is
    row ``i`` as an :class:`~thrustalloc.allocation.Allocation`.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> batch = ta.allocator("lp", ta.load_config("paper16")).allocate_batch([[0] * 6])
    >>> try:
    ...     batch.thrusts = batch.thrusts * 2
    ... except AttributeError as exc:
    ...     print(str(exc).split(";")[0])
    AllocationBatch.thrusts cannot be set
    >>> far = [0, 0, 0, 1.0, 0, 0]  # 1 N along x: out of reach
    >>> b = ta.allocator("lp", batch.config).allocate_batch([[0] * 6, far])
    >>> b.status.tolist(), str(b.error_bound[0]), bool(b.error_gap[1] < 1e-9)
    (['optimal', 'saturated'], 'nan', True)
    """

    def __init__(
        self,
        thrusts: FloatArray,
        requested: FloatArray,
        codes: np.ndarray,
        allocator: str,
        config: ThrusterConfig,
        options: Mapping[str, Any],
        backend: str = "",
        solve_time: float = float("nan"),
        iterations: np.ndarray | None = None,
        messages: Mapping[int, str] | None = None,
        backends: Mapping[int, str] | None = None,
        lazy: Callable[[int], str] | None = None,
        f_min: FloatArray | None = None,
        f_max: FloatArray | None = None,
        error_bound: FloatArray | None = None,
        error_gap: FloatArray | None = None,
    ) -> None:
        thrusts = _locked(thrusts)
        requested = _locked(requested)
        k = requested.shape[0]
        if thrusts.shape != (k, config.n) or requested.shape != (k, 6):
            raise ValueError(
                f"batch: thrusts {thrusts.shape} and requested {requested.shape} do not "
                f"match {k} wrenches of a {config.n}-thruster layout"
            )
        self.thrusts = thrusts
        self.requested = requested
        self.codes = _locked(codes, np.int8)
        self.iterations = _locked(np.full(k, -1) if iterations is None else iterations, np.int64)
        self.allocator = allocator
        self.config = config
        self.options = options
        self.backend = backend
        self.solve_time = solve_time
        self._messages = dict(messages or {})
        self._backends = dict(backends or {})
        self._lazy = lazy
        self.f_min = _locked(config.f_min if f_min is None else np.array(f_min))
        self.f_max = _locked(config.f_max if f_max is None else np.array(f_max))
        self.error_bound = _locked(np.full(k, np.nan) if error_bound is None else error_bound)
        self.error_gap = _locked(np.full(k, np.nan) if error_gap is None else error_gap)
        self.__dict__["_sealed"] = True

    def __setattr__(self, name: str, value: Any) -> None:
        if self.__dict__.get("_sealed", False):
            raise AttributeError(
                f"{type(self).__name__}.{name} cannot be set; a batch reports what was "
                "answered: allocate again for other answers"
            )
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__}.{name} cannot be deleted")

    def __len__(self) -> int:
        return self.requested.shape[0]

    @cached_property
    def status(self) -> np.ndarray:
        """Status value of each row (read-only array of str)."""
        return _locked(_NAMES[self.codes], _NAMES.dtype)

    @cached_property
    def valid(self) -> np.ndarray:
        """True where the thrusts are an executable answer (optimal or saturated)."""
        return _locked(self.codes <= SATURATED, bool)

    @cached_property
    def achieved(self) -> FloatArray:
        """Wrench each row's thrusts produce, shape (k, 6)."""
        return _locked(rows_times(self.thrusts, self.config.D))

    @cached_property
    def residual(self) -> FloatArray:
        """``achieved - requested``, shape (k, 6)."""
        return _locked(self.achieved - self.requested)

    @cached_property
    def fuel(self) -> FloatArray:
        """Sum of thrusts of each row, N, shape (k,)."""
        return _locked(self.thrusts.sum(axis=1))

    @cached_property
    def active(self) -> np.ndarray:
        """Boolean mask (k, n): thrusters with ``|F_i| > ACTIVE_RTOL * f_max_i``."""
        return _locked(np.abs(self.thrusts) > ACTIVE_RTOL * self.config.f_max, bool)

    @cached_property
    def cdop(self) -> FloatArray:
        """CDOP of each row's active set (:func:`thrustalloc.cdop`), shape (k,)."""
        sets, inverse = np.unique(self.active, axis=0, return_inverse=True)
        values = np.array([cdop(self.config, np.flatnonzero(s)) for s in sets])
        return _locked(values[np.asarray(inverse).ravel()] if len(sets) else np.zeros(0))

    def message(self, i: int) -> str:
        """Why row ``i`` has its status (empty for a plain optimum)."""
        i = range(len(self))[i]
        if i in self._messages:
            return self._messages[i]
        if self._lazy is not None:
            text = self._lazy(i)
            if text:
                return text
        code = int(self.codes[i])
        if code == OUT_OF_LIMITS:
            return limit_violations(self.config, self.thrusts[i], self.f_min, self.f_max)
        if code == SATURATED:
            return "demand outside the attainable set"
        return ""

    def __getitem__(self, i: int) -> Allocation:
        i = range(len(self))[i]
        return Allocation(
            self.thrusts[i].copy(),
            self.requested[i].copy(),
            STATUS_CODES[int(self.codes[i])],
            self.allocator,
            self.config,
            self.options,
            self._backends.get(i, self.backend),
            float("nan"),
            int(self.iterations[i]),
            self.message(i),
            "",
            float(self.error_bound[i]),
            float(self.error_gap[i]),
        )

    def counts(self) -> dict[str, int]:
        """Number of rows of each status."""
        c = np.bincount(self.codes, minlength=len(STATUS_CODES))
        return {s.value: int(c[i]) for i, s in enumerate(STATUS_CODES)}

    def __reduce__(self) -> tuple[Any, ...]:
        messages = dict(self._messages)
        if self._lazy is not None:  # a closure does not pickle: its messages are written out
            for i in np.flatnonzero(self.codes != OPTIMAL):
                messages.setdefault(int(i), self.message(int(i)))
        return (
            _rebuild_batch,
            (
                self.thrusts,
                self.requested,
                self.codes,
                self.allocator,
                self.config,
                {
                    k: dict(v) if isinstance(v, MappingProxyType) else v
                    for k, v in self.options.items()
                },
                self.backend,
                self.solve_time,
                self.iterations,
                messages,
                self._backends,
                None,
                self.f_min,
                self.f_max,
                self.error_bound,
                self.error_gap,
            ),
        )

    def __repr__(self) -> str:
        counts = ", ".join(f"{k}={v}" for k, v in self.counts().items() if v)
        return f"AllocationBatch({self.allocator}, {len(self)} wrenches: {counts or 'empty'})"


def _rebuild_batch(*args: Any) -> AllocationBatch:
    values = list(args)
    values[5] = MappingProxyType(dict(values[5]))
    return AllocationBatch(*values)


def check_wrenches(wrenches: ArrayLike) -> FloatArray:
    """Return ``wrenches`` as a private float array of shape (k, 6), or raise.

    Each row is checked as ``allocate()`` checks one wrench (six real finite numbers:
    no booleans, strings, complex numbers or masked entries); a real numeric array is
    checked all at once, any other sequence row by row.

    Raises
    ------
    DemandError
        Wrong shape or element type, or a row with NaN/inf; the message names the first
        bad row (counted from 1).
    """
    expected = f"expected shape (k, 6) ordered {', '.join(WRENCH_LABELS)}"
    if isinstance(wrenches, np.ndarray) and not isinstance(wrenches, np.ma.MaskedArray):
        if wrenches.ndim != 2 or wrenches.shape[1] != 6:
            raise DemandError(f"wrenches: {expected}, found shape {wrenches.shape}")
        if wrenches.dtype.kind in "fiu":
            with np.errstate(over="ignore"):  # a long double beyond float64 becomes inf
                w = np.array(wrenches, dtype=np.float64, order="C")  # rows, as the loops read
                total = w.sum()  # not finite when an entry is not (or the sum overflows)
            bad = ~np.isfinite(w).all(axis=1) if not np.isfinite(total) else np.zeros(0, bool)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise DemandError(
                    f"wrenches: row {i + 1}: must be finite, found {w[i].tolist()} "
                    f"({int(bad.sum())} such rows)"
                )
            return w
        rows: Any = list(wrenches)
    elif isinstance(wrenches, (str, bytes, bytearray)) or not hasattr(wrenches, "__len__"):
        raise DemandError(
            f"wrenches: {expected}, a sequence of wrenches; found {type(wrenches).__name__}"
        )
    else:
        rows = list(wrenches)  # type: ignore[call-overload]
    w = np.empty((len(rows), 6))
    for k, row in enumerate(rows):  # each row checked as allocate() checks a wrench
        try:
            w[k] = wrench_and_size(row)[0]
        except DemandError as exc:
            raise DemandError(f"wrenches: row {k + 1}: {exc}") from None
    return w


@dataclass
class BatchRows:
    """The rows' answers before they become an ``AllocationBatch`` (its arrays).

    Attributes
    ----------
    thrusts : ndarray, shape (k, n)
        Thrusts of each row, N.
    codes : ndarray of int8, shape (k,)
        Status codes, indices into :data:`STATUS_CODES`.
    iterations : ndarray of int, shape (k,)
        Solver iterations per row.
    messages, backends : dict of int to str
        A row's message, and its backend where another than the allocator's answered.
    lazy : callable, optional
        ``lazy(i)``: row ``i``'s message when it is not in ``messages`` (``""``: none).
    error_bound, error_gap : ndarray, shape (k,)
        A saturated row's certificate (NaN elsewhere; NaN rows when not given).

    Examples
    --------
    >>> from thrustalloc import Status
    >>> rows = BatchRows.empty(2, 3)
    >>> rows.set_row(1, [0.0, 0.1, 0.2], Status.SATURATED, 4, "out of reach", "highs", "simplex")
    >>> int(rows.codes[1]), rows.messages, rows.backends
    (1, {1: 'out of reach'}, {1: 'highs'})
    """

    thrusts: FloatArray
    codes: np.ndarray
    iterations: np.ndarray
    messages: dict[int, str] = field(default_factory=dict)
    backends: dict[int, str] = field(default_factory=dict)
    lazy: Callable[[int], str] | None = None
    error_bound: FloatArray = field(default_factory=lambda: np.empty(0))
    error_gap: FloatArray = field(default_factory=lambda: np.empty(0))

    def __post_init__(self) -> None:  # no certificate given: NaN rows
        if self.error_bound.shape != self.codes.shape:
            self.error_bound, self.error_gap = np.full((2, self.codes.shape[0]), np.nan)

    @classmethod
    def empty(cls, k: int, n: int) -> BatchRows:
        """Rows for ``k`` wrenches of an ``n``-thruster layout, to be filled by :meth:`set_row`."""
        return cls(np.empty((k, n)), np.empty(k, dtype=np.int8), np.empty(k, dtype=np.int64))

    def set_row(
        self,
        i: int,
        thrusts: ArrayLike,
        status: Status,
        iterations: int,
        message: str,
        backend: str,
        default_backend: str,
        certificate: tuple[float, float] = (np.nan, np.nan),
    ) -> None:
        """Write row ``i``'s answer, its certificate and its backend (when not the default)."""
        self.thrusts[i] = thrusts
        self.error_bound[i], self.error_gap[i] = certificate
        self.codes[i] = _CODE[status]
        self.iterations[i] = iterations
        if message:
            self.messages[i] = message
        if backend != default_backend:  # "" too: a failed row names none
            self.backends[i] = backend

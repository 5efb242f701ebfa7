"""Many wrenches at once: :class:`AllocationBatch` and the batch driver.

``alloc.allocate_batch(wrenches)`` takes an array of shape ``(k, 6)`` and returns one
:class:`AllocationBatch` of arrays. The answers are those of ``k`` calls of
``allocate()`` in turn (same thrusts, statuses and fuel; an allocator with a warm
start carries it from one row to the next, as in a loop), computed without a Python
loop per wrench where the allocator offers it: the ``lp`` allocator runs its compiled
kernel over the rows, ``pinv`` and ``nullspace`` are vectorised numpy, ``qp`` runs its
solver over the rows with the per-row Python work taken out. Any other allocator is
served by a loop over its own per-call method, with the same result type.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property
from time import perf_counter
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import ACTIVE_RTOL, Allocation, Status, limit_violations
from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.diagnostics import cdop
from thrustalloc.errors import DemandError

if TYPE_CHECKING:
    from thrustalloc.allocators.base import Allocator

__all__ = ["STATUS_CODES", "AllocationBatch", "run_batch"]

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

    Notes
    -----
    ``achieved``, ``residual``, ``fuel``, ``active``, ``valid`` and ``cdop`` are
    computed on first access (``cdop`` once per distinct active set). Every array is
    read-only; batches pickle (arrays stay read-only). ``batch[i]`` is row ``i`` as
    an :class:`~thrustalloc.allocation.Allocation`.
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
        return _locked(self.thrusts @ self.config.D.T)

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
        code = int(self.codes[i])
        if code == OUT_OF_LIMITS:
            return limit_violations(self.config, self.thrusts[i])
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
            self.backend,
            float("nan"),
            int(self.iterations[i]),
            self.message(i),
        )

    def counts(self) -> dict[str, int]:
        """Number of rows of each status."""
        c = np.bincount(self.codes, minlength=len(STATUS_CODES))
        return {s.value: int(c[i]) for i, s in enumerate(STATUS_CODES)}

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            _rebuild_batch,
            (
                self.thrusts,
                self.requested,
                self.codes,
                self.allocator,
                self.config,
                dict(self.options),
                self.backend,
                self.solve_time,
                self.iterations,
                self._messages,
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

    Raises
    ------
    DemandError
        Wrong shape, or a row with NaN/inf (the message names the first such row).
    """
    try:
        w = np.array(wrenches, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DemandError(f"wrenches: expected an array of shape (k, 6) numbers: {exc}") from None
    if w.ndim != 2 or w.shape[1] != 6:
        raise DemandError(
            f"wrenches: expected shape (k, 6) ordered {', '.join(WRENCH_LABELS)}, "
            f"found shape {w.shape}"
        )
    bad = ~np.isfinite(w).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DemandError(
            f"wrenches: row {i} must be finite, found {w[i].tolist()} ({int(bad.sum())} such rows)"
        )
    return w


def within_limits(alloc: Allocator, thrusts: FloatArray) -> np.ndarray:
    """Rows of ``thrusts`` (k, n) whose every thrust is inside the allocator's limits.

    The limits carry the allocator's slack (``LIMIT_RTOL * f_max``); NaN is outside.
    """
    t = thrusts.T  # (n, k): the reduction runs along the long axis
    ok = np.logical_and.reduce(t >= alloc._lo[:, None], axis=0)
    ok &= np.logical_and.reduce(t <= alloc._hi[:, None], axis=0)
    return ok


def loop_batch(
    alloc: Allocator, W: FloatArray
) -> tuple[FloatArray, np.ndarray, np.ndarray, dict[int, str]]:
    """The generic batch: the allocator's per-call method over the rows."""
    k = W.shape[0]
    thrusts = np.empty((k, alloc.config.n))
    codes = np.empty(k, dtype=np.int8)
    iters = np.empty(k, dtype=np.int64)
    messages: dict[int, str] = {}
    for i in range(k):
        x, status, it, message = alloc._allocate(W[i])[:4]
        thrusts[i] = x
        codes[i] = _CODE[status]
        iters[i] = it
        if message:
            messages[i] = message
    return thrusts, codes, iters, messages


def run_batch(alloc: Allocator, wrenches: ArrayLike) -> AllocationBatch:
    """Validate ``wrenches`` and allocate every row (see :meth:`Allocator.allocate_batch`)."""
    t0 = perf_counter()
    W = check_wrenches(wrenches)
    thrusts, codes, iters, messages = alloc._allocate_batch(W)
    return AllocationBatch(
        thrusts,
        W,
        codes,
        alloc.name,
        alloc.config,
        alloc.options,
        alloc.backend,
        perf_counter() - t0,
        iters,
        messages,
    )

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

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from time import perf_counter
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import ACTIVE_RTOL, Allocation, Status, limit_violations
from thrustalloc.allocators.verdict import CERT_RTOL, Check, Verdict
from thrustalloc.config import WRENCH_LABELS, ThrusterConfig, wrench_and_size
from thrustalloc.diagnostics import cdop
from thrustalloc.errors import DemandError

if TYPE_CHECKING:
    from thrustalloc.allocators.base import Allocator

__all__ = ["STATUS_CODES", "AllocationBatch", "BatchRows", "check_wrenches", "run_batch"]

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


def rows_times(X: FloatArray, A: FloatArray) -> FloatArray:
    """``X @ A.T`` for many short rows ``X`` (k, p) and a small ``A`` (q, p).

    By ``einsum``'s own loops rather than BLAS: for such skinny products a threaded
    BLAS spends more time waking its threads than computing (10x slower measured on a
    loaded 2-core machine).
    """
    return np.einsum("kj,ij->ki", X, A)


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
        backends: Mapping[int, str] | None = None,
        lazy: Callable[[int], str] | None = None,
        f_min: FloatArray | None = None,
        f_max: FloatArray | None = None,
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
                w = np.array(wrenches, dtype=np.float64)
            bad = ~np.isfinite(w).all(axis=1)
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
    """What an allocator's ``_allocate_batch`` returns (arrays become the batch's own)."""

    thrusts: FloatArray
    codes: np.ndarray
    iterations: np.ndarray
    messages: dict[int, str] = field(default_factory=dict)
    backends: dict[int, str] = field(default_factory=dict)
    lazy: Callable[[int], str] | None = None


def targets(alloc: Any, W: FloatArray) -> FloatArray:
    """The rows as ``allocate()`` hands them to the solvers: a huge demand scaled down.

    A demand whose largest component exceeds the allocator's ``_huge`` is solved for
    its direction at that size (see :mod:`thrustalloc.allocators._solved`); the rows
    are then answered in full by the per-call path, this only keeps the solvers' warm
    starts in step with a loop of ``allocate()``.
    """
    size = np.abs(W).max(axis=1, initial=0.0)
    huge = size > alloc._huge
    if not huge.any():
        return W
    T = W.copy()
    T[huge] *= (alloc._huge / size[huge])[:, None]
    return T


def answer_one(alloc: Allocator, w: FloatArray) -> tuple[Any, ...]:
    """One row as ``allocate()`` computes it, without the ``Allocation`` (lock held)."""
    size = float(np.abs(w).max())
    alloc._size = size
    if size <= alloc._huge:
        return alloc._allocate(w)
    with np.errstate(all="ignore"):
        return alloc._allocate(w)


def _slow_rows(alloc: Allocator, W: FloatArray, rows: np.ndarray, out: BatchRows) -> None:
    """Answer ``rows`` one by one through the allocator's per-call path."""
    if not len(rows):
        return
    with alloc._lock:
        for i in rows:
            x, status, it, message, backend = answer_one(alloc, W[i])[:5]
            i = int(i)
            out.thrusts[i] = x
            out.codes[i] = _CODE[status]
            out.iterations[i] = it
            if message:
                out.messages[i] = message
            if backend and backend != alloc.backend:
                out.backends[i] = backend


def loop_batch(alloc: Allocator, W: FloatArray) -> BatchRows:
    """The generic batch: the allocator's per-call path over the rows."""
    k = W.shape[0]
    out = BatchRows(
        np.empty((k, alloc.config.n)), np.empty(k, dtype=np.int8), np.empty(k, dtype=np.int64)
    )
    _slow_rows(alloc, W, np.arange(k), out)
    return out


def _met(v: Verdict, T: FloatArray, W: FloatArray) -> tuple[np.ndarray, np.ndarray, FloatArray]:
    """Rows met, rows inside the limits (finite), residual ``D F - C`` (6, k) (vectorised)."""
    Tt = T.T
    inside = np.logical_and.reduce(Tt >= v.lo[:, None], axis=0)
    inside &= np.logical_and.reduce(Tt <= v.hi[:, None], axis=0)
    with np.errstate(all="ignore"):
        R = np.einsum("ij,kj->ik", v.D, T) - W.T
        if v.l2:
            Rw = R * v.wv[:, None]
            ok = np.einsum("ij,ij->j", Rw, Rw) <= v._tol2
        else:
            ok = np.logical_and.reduce(np.abs(R) <= v.tol, axis=0)
    return inside & ok, inside, R


def _out_of_reach(
    v: Verdict, W: FloatArray, R: FloatArray, extra: FloatArray | None = None
) -> np.ndarray:
    """:meth:`Verdict.out_of_reach` (cheap certificates) for rows of ``W``, vectorised.

    ``extra`` (rows, 6) are more candidate directions (a solver's dual values), held to
    the same test: ``y . C`` above the most the thrusters make along ``y``.
    """
    with np.errstate(all="ignore"):  # huge rows overflow here; they are not certified by it
        tol = CERT_RTOL * (v.row_mag + np.abs(W))
        found = np.any(W - v.row_max > tol, axis=1) | np.any(v.row_min - W > tol, axis=1)
        gap = -R.T  # C - D F
        candidates = [v.wv**2 * W, v.wv**2 * gap, v.wv * np.sign(gap)]
        if extra is not None:
            candidates.append(extra)
        for Y in candidates:
            P = np.einsum("kj,ji->ki", Y, v.D)
            h = np.maximum(P * v.f_min, P * v.f_max)
            margin = np.einsum("ij,ij->i", Y, W) - h.sum(axis=1)
            size = np.einsum("ij,ij->i", np.abs(Y), np.abs(W)) + np.abs(h).sum(axis=1)
            found |= np.isfinite(margin) & (margin > CERT_RTOL * size) & np.any(Y != 0, axis=1)
    return found


def closed_form_batch(alloc: Allocator, W: FloatArray, thrusts: FloatArray) -> BatchRows:
    """Statuses of closed-form thrusts (``pinv``, ``nullspace``) by the vectorised verdict.

    Met rows are ``optimal``, finite rows outside the limits ``out_of_limits``; any
    other row (not finite, wrench missed, huge demand) goes through ``allocate()``'s
    own path.
    """
    k = W.shape[0]
    met, inside, _ = _met(alloc._verdict, thrusts, W)
    finite = np.isfinite(thrusts).all(axis=1)
    codes = np.where(met, OPTIMAL, OUT_OF_LIMITS).astype(np.int8)
    out = BatchRows(np.ascontiguousarray(thrusts), codes, np.full(k, -1, dtype=np.int64))
    slow = ~met & ~(finite & ~inside)
    slow |= np.abs(W).max(axis=1, initial=0.0) > alloc._huge
    _slow_rows(alloc, W, np.flatnonzero(slow), out)
    return out


def solved_batch(
    alloc: Any,
    W: FloatArray,
    first: tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray] | None,
    note: Callable[[int], str] | None = None,
    directions: FloatArray | None = None,
) -> BatchRows:
    """Statuses of a solver allocator's first-backend answers, by the vectorised verdict.

    ``first`` is ``(thrusts, claims_met, settled, iterations)`` for every row, from
    the first backend of the chain run over the rows; rows it did not settle, huge
    demands and any answer the verdict does not accept at once go through
    ``allocate()``'s own path (the rest of the chain, the feasibility check).
    ``note(i)`` is the allocator's note on a saturated row (else the verdict's);
    ``directions`` (k, 6), optional, are more candidate separating directions per row.
    """
    k = W.shape[0]
    n = alloc.config.n
    if first is None:
        return loop_batch(alloc, W)
    thrusts, claims, settled, iters = first
    v = alloc._verdict
    met, inside, R = _met(v, thrusts, W)
    codes = np.full(k, FAILED, dtype=np.int8)
    codes[met & settled] = OPTIMAL
    maybe = settled & ~met & ~claims & inside
    sat = np.zeros(k, dtype=bool)
    if maybe.any():
        rows = np.flatnonzero(maybe)
        extra = None if directions is None else directions[rows]
        sat[rows] = _out_of_reach(v, W[rows], R[:, rows], extra)
    out = BatchRows(thrusts if thrusts.shape == (k, n) else np.empty((k, n)), codes, iters)
    # rows no cheap certificate settles: the allocator's own verdict, with its
    # independent feasibility check, on the same answer (as allocate() does)
    reach = alloc._stages[0].reach
    for i in np.flatnonzero(maybe & ~sat):
        check, detail = v.judge(thrusts[i], W[i], reach)
        if check is Check.MET:
            codes[i] = OPTIMAL
        elif check is Check.OUT_OF_REACH:
            sat[i] = True
            what = note(i) if note is not None else ""
            out.messages[int(i)] = f"demand outside the attainable set: {what or detail}"
    codes[sat] = SATURATED
    if sat.any():
        l2 = v.l2
        wv = v.wv

        def lazy(i: int) -> str:
            if not sat[i]:
                return ""
            what = note(i) if note is not None else ""
            if not what:
                err = R[:, i]
                err = float(np.linalg.norm(wv * err)) if l2 else float(np.abs(err).max())
                what = f"weighted wrench error {err:.6g} N" if l2 else f"wrench error {err:.6g}"
            return f"demand outside the attainable set: {what}"

        out.lazy = lazy
    slow = ~(codes == OPTIMAL) & ~sat
    slow |= np.abs(W).max(axis=1, initial=0.0) > alloc._huge
    _slow_rows(alloc, W, np.flatnonzero(slow), out)
    return out


def call_rows(alloc: Allocator, W: FloatArray) -> BatchRows:
    """The rows through :meth:`Allocator.allocate` itself, one call each.

    For the per-call state a batch kernel does not carry: a rate limit (each row's
    window comes from the previous row's command) and thrusters held fixed (their
    thrust set exactly).
    """
    k = W.shape[0]
    out = BatchRows(
        np.empty((k, alloc.config.n)), np.empty(k, dtype=np.int8), np.empty(k, dtype=np.int64)
    )
    for i in range(k):
        a = alloc.allocate(W[i])
        out.thrusts[i] = a.thrusts
        out.codes[i] = _CODE[a.status]
        out.iterations[i] = a.iterations
        if a.message:
            out.messages[i] = a.message
        if a.backend and a.backend != alloc.backend:
            out.backends[i] = a.backend
    return out


def run_batch(alloc: Allocator, wrenches: ArrayLike) -> AllocationBatch:
    """Validate ``wrenches`` and allocate every row (see :meth:`Allocator.allocate_batch`)."""
    t0 = perf_counter()
    W = check_wrenches(wrenches)
    if alloc._rate is not None or alloc._any_fixed:
        rows = call_rows(alloc, W)
    else:
        rows = alloc._allocate_batch(W)
    return AllocationBatch(
        rows.thrusts,
        W,
        rows.codes,
        alloc.name,
        alloc.config,
        alloc.options,
        alloc.backend,
        perf_counter() - t0,
        rows.iterations,
        rows.messages,
        rows.backends,
        rows.lazy,
        alloc.f_min,
        alloc.f_max,
    )

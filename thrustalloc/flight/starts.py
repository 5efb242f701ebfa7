"""The start-basis table of the exact LP: optimal bases by the orthant of the demand.

A basis of the exact LP (``min cost.u  s.t.  M u = b``, ``lb <= u <= ub``) with every
nonbasic thrust at the bound its reduced cost asks for is dual feasible whatever ``b``
and the bounds; it is optimal for ``b`` exactly when its basic values
``B^-1 (b - M_N u_N)`` lie within their bounds. :func:`start_table` solves the exact LP
with the library's simplex for demands of the whole attainable set (thrusts drawn
uniformly inside the layout's limits, scaled by a uniform factor in ``(0, 1]``), keeps
every basis it finds that a check of its own shows optimal, and lists, for each of the
64 sign patterns of the demand, the bases most often optimal there. The C code tests
the bases of a demand's pattern on a call that its previous basis does not settle and
starts from the one nearest to primal feasible (an optimal one when there is one).
"""

from __future__ import annotations

import hashlib
import threading
from collections import Counter, OrderedDict

import numpy as np
from numpy.typing import NDArray

from thrustalloc.solvers import LP, get_backend

__all__ = ["START_PER_PATTERN", "START_SAMPLES", "START_SEED", "orthant", "start_tables"]

#: Demands the exact LP is solved for, to find its optimal bases.
START_SAMPLES = 4000
#: Most bases listed for one sign pattern of the demand, in each of the three LPs. Only
#: the exact LP has a table: its least fuel is one vertex (the tie-broken weights), so
#: any path of pivots ends on it. The least error and the least fuel at that error keep
#: the library's path: LP 2's optimum is flat to the solvers' tolerances and follows
#: e* (LP 1's) to round-off, so another path in either ends elsewhere within them (fuel
#: apart by up to 1e-11 relative, measured on 10^4 demands a layout).
START_PER_PATTERN = (8, 0, 0)
#: Seed of the demands drawn.
START_SEED = 20120926

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Layouts whose tables this process keeps (a copy, pickle or rebuild of a
#: FlightAllocator then costs no new solves: 4000 of them take 1-2 s).
CACHED_LAYOUTS = 16
_cache: OrderedDict[bytes, list[dict[str, np.ndarray]]] = OrderedDict()
_cache_lock = threading.Lock()


def orthant(b: FloatArray) -> int:
    """The sign pattern of ``b``: bit ``i`` set when ``b[i] > 0``.

    Examples
    --------
    >>> orthant(np.array([1.0, -1.0, 0.0, 2.0, -3.0, 0.5]))
    41
    """
    return int(sum(1 << i for i in range(len(b)) if b[i] > 0.0))


def _optimal_basis(
    M: FloatArray, cost: FloatArray, lb: FloatArray, ub: FloatArray, b: FloatArray, basis
) -> tuple[FloatArray, IntArray] | None:
    """``(B^-1, thrusts at their upper bound)`` when ``basis`` is optimal for ``b``, else None.

    Checked here on its own: dual feasible (reduced costs of the nonbasic thrusts at
    the bounds their signs ask for) and basic values within the bounds.
    """
    B = M[:, basis]
    if np.linalg.cond(B) > 1e10:
        return None
    binv = np.linalg.inv(B)
    d = cost - M.T @ (binv.T @ cost[basis])
    nonbasic = np.setdiff1d(np.arange(M.shape[1]), basis)
    up = nonbasic[d[nonbasic] < 0.0]
    if not np.all(np.isfinite(ub[up])):
        return None
    u = lb.copy()
    u[up] = ub[up]
    u[basis] = 0.0
    xb = binv @ (b - M @ u)
    tol = 1e-9 * max(1.0, float(np.abs(ub[np.isfinite(ub)]).max()))
    if np.all(xb >= lb[basis] - tol) and np.all(xb <= ub[basis] + tol):
        return binv, up.astype(np.int64)
    return None


def _tables_of(
    found: dict[tuple[int, ...], tuple[FloatArray, IntArray]], counts: list[Counter], per: int
) -> dict[str, np.ndarray]:
    """The arrays of one LP's table from the bases found and their counts by pattern."""
    keep: dict[tuple[int, ...], int] = {}
    lists: list[list[int]] = []
    for c in counts:
        lists.append([keep.setdefault(b, len(keep)) for b, _ in c.most_common(per)])
    bases = list(keep)
    ups = [found[b][1] for b in bases]
    return {
        "SB": np.concatenate([found[b][0].ravel() for b in bases] or [np.zeros(0)]),
        "START_BASIS": np.array(bases, dtype=np.int64).reshape(-1),
        "START_UPAT": np.cumsum([0] + [len(u) for u in ups]).astype(np.int64),
        "START_UP": np.concatenate([*ups, np.zeros(0, np.int64)]).astype(np.int64),
        "START_AT": np.cumsum([0] + [len(r) for r in lists]).astype(np.int64),
        "START_LIST": np.array([e for r in lists for e in r], dtype=np.int64),
    }


class _Solver:
    """One LP on the library's simplex, and the optimal bases it finds by pattern."""

    def __init__(self, A: FloatArray, cost: FloatArray, lb: FloatArray, ub: FloatArray):
        self.A, self.cost, self.lb, self.ub = A, cost, lb, ub
        problem = LP(cost, A_eq=A, b_eq=np.zeros(A.shape[0]), lb=lb, ub=ub)
        self.prepared = get_backend("simplex").prepare(problem)
        self.found: dict[tuple[int, ...], tuple[FloatArray, IntArray]] = {}
        self.counts: list[Counter] = [Counter() for _ in range(64)]

    def solve(self, b: FloatArray) -> tuple[str, float]:
        """Status and objective for ``b``; an optimal basis that checks is counted."""
        sol = self.prepared.solve(b_eq=b)
        kernel = self.prepared.kernel_arrays
        status = sol.status.value
        if status != "optimal" or kernel is None:
            return status, 0.0
        m = self.A.shape[0]
        basis = tuple(sorted(int(j) for j in kernel[1][8 : 8 + m]))
        checked = _optimal_basis(self.A, self.cost, self.lb, self.ub, b, list(basis))
        if checked is not None:
            self.found.setdefault(basis, checked)
            self.counts[orthant(b[:6])][basis] += 1
        return status, float(self.cost @ sol.x)


def start_tables(
    A: list[FloatArray],
    cost: list[FloatArray],
    lb: list[FloatArray],
    ub: list[FloatArray],
    error_rtol: float,
    error_atol: float,
) -> list[dict[str, np.ndarray]]:
    """The optimal bases of the three LPs, by the sign pattern of the demand.

    Parameters
    ----------
    A, cost, lb, ub : list of ndarray
        Rows (the first ``n`` columns are the scaled thrusts), costs and the layout's
        bounds of the three LPs.
    error_rtol, error_atol : float
        LP 2's bound on the error is ``e* (1 + error_rtol) + error_atol``.

    Returns
    -------
    list of dict
        For each LP: ``SB``, ``B^-1`` of each basis row by row (float); the int
        arrays ``START_BASIS`` (``m`` a basis), ``START_UPAT`` (offsets into
        ``START_UP``, the nonbasic columns a basis puts at their upper bound),
        ``START_AT`` (65 offsets into ``START_LIST``, one range a sign pattern) and
        ``START_LIST`` (bases, most often optimal first).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.flight.generate import flight_data
    >>> t = flight_data(ta.load_config("paper16")).tables
    >>> len(t["START_AT0"]), t["START_BASIS0"].size == 6 * len(t["START_UPAT0"][:-1])
    (65, True)
    """
    digest = hashlib.sha256(repr((error_rtol, error_atol)).encode())
    for arrays in (A, cost, lb, ub):
        for a in arrays:
            digest.update(repr(a.shape).encode())
            digest.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    key = digest.digest()
    with _cache_lock:
        tables = _cache.get(key)
        if tables is not None:
            _cache.move_to_end(key)
    if tables is None:
        tables = _solved_tables(A, cost, lb, ub, error_rtol, error_atol)
        with _cache_lock:
            _cache[key] = tables
            while len(_cache) > CACHED_LAYOUTS:
                _cache.popitem(last=False)
    return [{name: v.copy() for name, v in t.items()} for t in tables]


def _solved_tables(
    A: list[FloatArray],
    cost: list[FloatArray],
    lb: list[FloatArray],
    ub: list[FloatArray],
    error_rtol: float,
    error_atol: float,
) -> list[dict[str, np.ndarray]]:
    """:func:`start_tables` computed: the simplex solves and the bases they end on."""
    n = len(cost[0])
    rng = np.random.default_rng(START_SEED)
    lps = [_Solver(*parts) for parts in zip(A, cost, lb, ub)]
    lo, hi = lb[0], ub[0]
    for _ in range(START_SAMPLES):
        u = lo + rng.uniform(0.0, 1.0, n) * (hi - lo)
        b = A[0] @ u * np.exp(rng.uniform(np.log(0.05), np.log(10.0)))
        if lps[0].solve(b)[0] != "infeasible" or START_PER_PATTERN[1] == 0:
            continue
        status, e = lps[1].solve(b)
        if status == "optimal" and START_PER_PATTERN[2] > 0:
            lps[2].solve(np.append(b, e * (1 + error_rtol) + error_atol))
    return [_tables_of(s.found, s.counts, per) for s, per in zip(lps, START_PER_PATTERN)]

r"""Explicit LP backend: precomputed optimal bases, for LPs re-solved with a new ``b_eq``.

For ``min c'x  s.t.  A x = b,  lb <= x <= ub`` with ``A`` of full row rank ``m``, finite
bounds and only ``b`` changing between solves, whether a basis is *dual feasible*
does not depend on ``b``. A basis is ``m`` columns ``B`` of ``A``; its reduced costs are

.. math:: r = c - A^T y, \qquad y = B^{-T} c_B ,

and it is dual feasible with each nonbasic variable at its lower bound where
``r_j > 0`` and at its upper bound where ``r_j < 0`` (either where ``r_j = 0``).
Preparation enumerates every nonsingular basis once with these assignments and keeps
``B^{-1}``, ``y`` and the reduced costs. For a given ``b`` the basic values are
``x_B = B^{-1} (b - A_N x_N)``; a basis whose ``x_B`` lies within its bounds is primal
and dual feasible, hence an exact optimal vertex (to round-off). A solve tries the
previous solve's basis (unless the last two solves both needed another). Otherwise it
tries the bases with every nonbasic variable at its lower bound whose dual vector
maximises ``y^T (b - A lb)``: by weak duality a fitting one among them lies on that
dual vertex. Failing that it computes every tabulated basis's dual objective
``y^T b + r^T x_N`` in one matrix product: none exceeds the optimum and a fitting
basis attains it, so only the bases tied with the largest value are evaluated. Of the
bases that fit, the one with the largest bound margin is taken.

Dual feasibility does not depend on the bounds either, so new bounds
(:meth:`Prepared.set_bounds`) keep the tables valid: only the nonbasic offsets move.
The terms that depend on the bounds (``A lb`` and the dual objectives' ``r^T x_N``)
are recomputed when the bounds change, the latter only when a search needs it (one
matrix-vector product over the table: for a 16-thruster layout and its 2688 bases,
about the cost of one search). Equal bounds (a fixed variable) are allowed.

When no basis fits (the LP is infeasible, or a degenerate optimum was not tabulated)
the solve goes to an exact fallback backend (HiGHS by default), prepared once and
warm-started. The fallback also takes every problem the method does not apply to:
inequality rows, ``A`` not of full row rank, more than ``max_bases`` bases, or a
change of ``c`` after preparation; and every solve while a bound is infinite.
"""

from __future__ import annotations

from itertools import combinations, product
from math import comb
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .base import Backend, Prepared
from .problems import LP, QP, FloatArray, SolverStatus

__all__ = ["ExplicitBackend"]

#: Bases are enumerated in batches of this many (bounds the memory of preparation).
_BATCH = 20_000

#: A basis with more nonbasic variables of zero reduced cost than this is tabulated
#: with those variables at their lower bounds only (2**k assignments otherwise).
_MAX_FREE = 3


class _Facet:
    """Bases sharing one dual vertex ``y``, every nonbasic variable at its lower bound.

    ``K`` stacks their ``B^{-1}``, row ``j`` of basis ``k`` at ``j * count + k``, so
    ``K @ b`` reshaped ``(m, count)`` has one basis per column. Their basic values are
    ``x_B = B^{-1} (b - A lb) + lb_B``, within bounds when
    ``|K b - centre| <= limit`` with ``centre = K A lb + (ub_B - lb_B) / 2`` and
    ``limit = (ub_B - lb_B) / 2 + tol``; :meth:`refresh` recomputes both for new bounds.
    """

    def __init__(self, rows: np.ndarray, cols: np.ndarray, inv: FloatArray, tol: float) -> None:
        m = cols.shape[1]
        self.rows = rows  # indices into the full table
        self.count = len(rows)
        self.K = np.ascontiguousarray(inv.transpose(1, 0, 2).reshape(m * self.count, m))
        self.cols_f = cols.T.ravel()
        self.tol = tol
        self.version = -1
        self.centre = self.limit = np.empty(0)

    def refresh(self, A_lb: FloatArray, span: FloatArray, version: int) -> None:
        half = 0.5 * span[self.cols_f]
        self.centre = self.K @ A_lb + half
        self.limit = half + self.tol
        self.version = version


def _nonsingular_bases(
    A: FloatArray, cond_max: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Column sets, inverses and condition numbers of every basis with cond < ``cond_max``."""
    m, n = A.shape
    keep_cols, keep_inv, keep_cond = [], [], []
    it = combinations(range(n), m)
    remaining = comb(n, m)
    while remaining:
        k = min(_BATCH, remaining)
        remaining -= k
        cols = np.fromiter(
            (i for _ in range(k) for i in next(it)), dtype=np.intp, count=k * m
        ).reshape(k, m)
        B = np.moveaxis(A[:, cols], 1, 0)  # (k, m, m)
        sv = np.linalg.svd(B, compute_uv=False)
        ok = sv[:, -1] * cond_max > sv[:, 0]
        if ok.any():
            keep_cols.append(cols[ok])
            keep_inv.append(np.linalg.inv(B[ok]))
            keep_cond.append(sv[ok, 0] / sv[ok, -1])
    if not keep_cols:
        return np.empty((0, m), np.intp), np.empty((0, m, m)), np.empty(0)
    return np.concatenate(keep_cols), np.concatenate(keep_inv), np.concatenate(keep_cond)


def _assignments(reduced: FloatArray, basic: np.ndarray, tol: float) -> list[np.ndarray]:
    """Dual-feasible nonbasic assignments of one basis: True = at the upper bound."""
    n = reduced.size
    nonbasic = np.ones(n, bool)
    nonbasic[basic] = False
    upper = nonbasic & (reduced < -tol)
    free = np.flatnonzero(nonbasic & (np.abs(reduced) <= tol))
    if free.size > _MAX_FREE:
        return [upper]
    out = []
    for bits in product((False, True), repeat=free.size):
        u = upper.copy()
        u[free] = bits
        out.append(u)
    return out


def _has_free(reduced: FloatArray, basic: np.ndarray, tol: float) -> bool:
    """True when a nonbasic variable of the basis has a zero reduced cost (a tie)."""
    nonbasic = np.ones(reduced.size, bool)
    nonbasic[basic] = False
    return bool(np.any(nonbasic & (np.abs(reduced) <= tol)))


class _ExplicitPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        from . import get_backend  # the package registry (no cycle at import time)

        super().__init__(backend, problem)
        settings = dict(settings)
        fallback = str(settings.pop("fallback"))
        max_bases = int(settings.pop("max_bases"))
        cond_max = float(settings.pop("cond_max"))
        dual_tol = float(settings.pop("dual_tol"))
        self._tol = float(settings.pop("primal_tol"))
        self._fallback = get_backend(fallback).prepare(problem, **settings)
        self._fast = self._tabulate(problem, max_bases, cond_max, dual_tol)

    def _tabulate(
        self, problem: LP | QP, max_bases: int, cond_max: float, dual_tol: float
    ) -> bool:
        """Build the basis table; False when the method does not apply."""
        if not isinstance(problem, LP) or problem.A_eq is None or problem.A_ub is not None:
            return False
        A, lb, ub, c = problem.A_eq, problem.lb, problem.ub, problem.c
        m, n = A.shape
        if not (np.isfinite(lb).all() and np.isfinite(ub).all()):
            return False
        if m > n or comb(n, m) > max_bases or np.linalg.matrix_rank(A) < m:
            return False
        cols, inv, cond = _nonsingular_bases(A, cond_max)
        if not len(cols):
            return False
        y = np.einsum("kji,kj->ki", inv, c[cols])  # B^{-T} c_B
        reduced = c[None, :] - y @ A
        # a reduced cost within round-off of zero (which grows with the basis' condition)
        # counts as zero: both bounds are then optimal for that variable
        tols = np.maximum(dual_tol, 1e-15 * cond) * max(1.0, float(np.abs(c).max()))
        rows: list[tuple[int, np.ndarray, bool]] = []
        for k in range(len(cols)):
            options = _assignments(reduced[k], cols[k], float(tols[k]))
            tie = len(options) > 1 or _has_free(reduced[k], cols[k], float(tols[k]))
            rows += [(k, u, tie) for u in options]
        index = np.array([k for k, _, _ in rows], dtype=np.intp)
        uppers = np.array([u for _, u, _ in rows])
        self._ties = np.array([t for _, _, t in rows], dtype=bool)
        r = reduced[index]
        r[np.arange(len(index))[:, None], cols[index]] = 0.0  # exactly 0 at basic columns
        self._A = A
        self._cols = cols[index]  # (R, m)
        self._inv = inv[index]  # (R, m, m)
        self._uppers = uppers  # (R, n)
        self._Y = np.ascontiguousarray(y[index])  # (R, m)
        self._RL = np.where(uppers, 0.0, r)  # reduced costs of variables at the lower bound
        self._RU = np.where(uppers, r, 0.0)  # ... at the upper bound
        self._YT = np.ascontiguousarray(self._Y.T)
        self._scale = max(1.0, float(np.abs(c).max()))
        # rows with every nonbasic variable at its lower bound, grouped by dual vertex:
        # a fitting one maximises y.(b - A lb) among them (weak duality, any bounds)
        low = np.flatnonzero(~uppers.any(axis=1))
        self._facets: list[_Facet] = []
        self._FY = np.empty((0, m))
        if low.size:
            _, first, facet = np.unique(
                np.round(self._Y[low] / self._scale, 9),
                axis=0,
                return_index=True,
                return_inverse=True,
            )
            facet = facet.ravel()
            self._FY = self._Y[low[first]]
            for f in range(len(first)):
                sel = low[facet == f]
                self._facets.append(_Facet(sel, self._cols[sel], self._inv[sel], self._tol))
        self._bounds_changed()
        self._last = 0
        self._warm_key = (-1, -1)
        self._misses = 0
        self.bases = len(index)
        return True

    def _bounds_changed(self) -> None:
        """New bounds: the dual objective offsets of every row (one matrix product)."""
        self._finite = bool(np.isfinite(self.lb).all() and np.isfinite(self.ub).all())
        self._version = getattr(self, "_version", -1) + 1
        if self._finite:
            self._A_lb = self._A @ self.lb
            self._span = self.ub - self.lb
            self._FY_off = self._FY @ self._A_lb
            self._offset: FloatArray | None = None  # of every row: computed when needed

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if self._fast and changed & (self.COST | self.B_UB):
            self._fast = False  # the table was built for the prepared c
        if self._fast and changed & (self.LB | self.UB):
            self._bounds_changed()
        if self._fast and self._finite:
            x = self._vertex(self.b_eq)
            if x is not None:
                return x, SolverStatus.OPTIMAL, 0, "optimal (explicit basis)"
        sol = self._fallback.solve(
            c=self.cost, b_eq=self.b_eq, b_ub=self.b_ub, lb=self.lb, ub=self.ub
        )
        x = None if sol.status is not SolverStatus.OPTIMAL else sol.x
        return x, sol.status, sol.iterations, f"{sol.raw_status} ({self._fallback.backend})"

    def reset(self) -> None:
        """Forget the previous basis and reset the fallback."""
        if self._fast:
            self._last = 0
            self._misses = 0
        self._fallback.reset()

    def solve_x(
        self, *, q: ArrayLike | None = None, b_eq: ArrayLike | None = None
    ) -> FloatArray | None:
        """The optimal vertex from the tables for a new ``b_eq``, else the generic solve."""
        if self._fast and self._finite and not self._pending and q is None and b_eq is not None:
            np.copyto(self.b_eq, b_eq, casting="unsafe")
            x = self._vertex(self.b_eq)
            if x is not None:
                return x
        return super().solve_x(q=q, b_eq=b_eq)

    def _vertex(self, b: FloatArray) -> FloatArray | None:
        """The optimal vertex from the table, or None when no tabulated basis fits."""
        k = self._last
        # after two misses in a row the previous basis is tried only every 16th solve:
        # consecutive control demands share a basis, unrelated ones rarely do
        miss = self._misses
        # a basis with ties may be one of several optimal vertices: then search, so the
        # answer depends on b (and the bounds) alone, never on the previous solve
        if (miss < 2 or miss % 16 == 0) and not self._ties[k]:
            if self._warm_key != (k, self._version):
                cols = self._cols[k]
                xn = np.where(self._uppers[k], self.ub, self.lb)
                xn[cols] = 0.0
                lo, hi = self.lb[cols], self.ub[cols]
                self._warm_x = xn
                self._warm_off = self._inv[k] @ (self._A @ xn)
                self._warm_centre = self._warm_off + 0.5 * (lo + hi)
                self._warm_limit = 0.5 * (hi - lo) + self._tol
                self._warm_key = (k, self._version)
            w = self._inv[k] @ b
            if not np.count_nonzero(np.abs(w - self._warm_centre) > self._warm_limit):
                self._misses = 0
                x = self._warm_x.copy()
                x[self._cols[k]] = w - self._warm_off
                return x
        self._misses = miss + 1
        return self._search(b)

    def _search(self, b: FloatArray) -> FloatArray | None:
        """Search the table: the best dual vertex at lower bounds first, then all rows."""
        if self._facets:
            values = self._FY @ b
            values -= self._FY_off
            f = int(values.argmax())
            found = self._fit(self._facets[f], b)
            if found is not None:
                return found
        return self._search_all(b)

    def _fit(self, facet: _Facet, b: FloatArray) -> FloatArray | None:
        """The vertex of the basis of ``facet`` with the largest bound margin, if one fits."""
        if facet.version != self._version:
            facet.refresh(self._A_lb, self._span, self._version)
        g0 = facet.K @ b
        g = g0 - facet.centre
        np.abs(g, out=g)
        g -= facet.limit
        worst = g.reshape(-1, facet.count).max(axis=0)
        k = int(worst.argmin())
        if worst[k] > 0:
            return None
        row = int(facet.rows[k])
        cols = self._cols[row]
        x = np.array(self.lb)
        x[cols] = 0.0
        x[cols] = self._inv[row] @ (b - self._A @ x)
        self._last = row
        self._misses = 0
        return x

    def _search_all(self, b: FloatArray) -> FloatArray | None:
        """The row of largest dual objective that is primal feasible (weak duality).

        Row ``k``'s dual objective is ``y_k . b + r_k . x_N`` (``x_N`` its nonbasic
        values); no row exceeds the optimum, and a primal-feasible row attains it. So
        only the rows tied with the largest value are checked.
        """
        if self._offset is None:
            self._offset = self._RL @ self.lb
            self._offset += self._RU @ self.ub
        g = b @ self._YT
        g += self._offset
        best = float(g.max())
        cand = np.flatnonzero(g >= best - 1e-9 * max(self._scale, abs(best)))
        cols = self._cols[cand]
        xn = np.where(self._uppers[cand], self.ub, self.lb)
        np.put_along_axis(xn, cols, 0.0, axis=1)
        rhs = b - xn @ self._A.T  # (c, m)
        z = np.einsum("kij,kj->ki", self._inv[cand], rhs)
        lo, hi = self.lb[cols], self.ub[cols]
        worst = np.maximum(lo - z, z - hi).max(axis=1)
        j = int(worst.argmin())
        if worst[j] > self._tol:
            return None
        self._last = int(cand[j])
        self._misses = 0
        x = xn[j]
        x[cols[j]] = z[j]
        return x


class ExplicitBackend(Backend):
    """Exact LP solutions from precomputed optimal bases (see the module docstring).

    Made for small allocation LPs solved every control cycle with a new right-hand
    side: a solve is a few small matrix products. Answers are exact vertices; problems
    or solves the tables cannot answer go to the ``fallback`` backend (default
    ``"highs"``), so the results are those of an exact solver either way. Settings:
    ``fallback``, ``max_bases`` (largest number of bases to enumerate, default
    20,000: a search of the tables then stays well under a millisecond; larger
    problems go to the fallback), ``cond_max`` (bases with a larger condition number
    are skipped, 1e10),
    ``dual_tol`` (1e-12, relative to ``max |c|``, raised to ``1e-15 cond(B)`` for an
    ill-conditioned basis) and ``primal_tol`` (1e-12: how far a basic value may lie
    outside its bounds); any other setting goes to the fallback. A solve reuses the
    previous basis only when that basis has no zero reduced cost (so its vertex is the
    only optimum); otherwise it searches the tables, so the answer is a function of
    ``b`` and the bounds alone, never of the order of solves.
    """

    name = "explicit"
    kinds = frozenset({"lp"})
    requires = ("highspy",)  # the default fallback
    approximate: frozenset[str] = frozenset()
    install = "pip install highspy"
    defaults: ClassVar[dict[str, Any]] = {
        "fallback": "highs",
        "max_bases": 20_000,
        "cond_max": 1e10,
        "dual_tol": 1e-12,
        "primal_tol": 1e-12,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _ExplicitPrepared(self.name, problem, settings)

r"""Explicit LP backend: precomputed optimal bases, for LPs re-solved with a new ``b_eq``.

For ``min c'x  s.t.  A x = b,  lb <= x <= ub`` with ``A`` of full row rank ``m``, finite
bounds and only ``b`` changing between solves, whether a basis is *dual feasible*
does not depend on ``b``. A basis is ``m`` columns ``B`` of ``A``; its reduced costs are

.. math:: r = c - A^T y, \qquad y = B^{-T} c_B ,

and it is dual feasible with each nonbasic variable at its lower bound where
``r_j > 0`` and at its upper bound where ``r_j < 0`` (either where ``r_j = 0``).
Preparation enumerates every nonsingular basis once with these assignments and keeps
``B^{-1}`` and the offset of the nonbasic variables. For a given ``b`` the basic values
are ``x_B = B^{-1} (b - A_N x_N)``; a basis whose ``x_B`` lies within its bounds is
primal and dual feasible, hence an exact optimal vertex (to round-off). A solve
tries the previous solve's basis (unless the last two solves both needed another).
Otherwise, among the bases with every nonbasic variable at its lower bound, a fitting
one has a dual vector maximising ``y_B^T (b - A lb)`` (weak duality), so the bases of
that dual vertex are evaluated first, in one matrix product; then the other
assignments. Of the bases that fit, the one with the largest bound margin is taken.

When no basis fits (the LP is infeasible, or a degenerate optimum was not tabulated)
the solve goes to an exact fallback backend (HiGHS by default), prepared once and
warm-started. The fallback also takes every problem the method does not apply to:
inequality rows, an infinite bound, ``A`` not of full row rank, more than
``max_bases`` bases, or a change of ``c``, ``lb`` or ``ub`` after preparation.
"""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass(frozen=True, eq=False)
class _Group:
    """Bases evaluated together: ``x_B = inv @ b - off`` must lie in ``[lo, hi]``.

    ``K`` holds every basis's ``B^{-1}`` stacked row ``j`` of basis ``k`` at
    ``j * count + k`` (Fortran order), so ``K @ b`` reshaped ``(m, count)`` has one
    basis per column and the bound test reduces along the short axis.
    """

    count: int
    cols: np.ndarray  # (count, m) basic columns
    inv: FloatArray  # (count, m, m)
    off: FloatArray  # (count, m)
    template: FloatArray  # (count, n) nonbasic values, zeros at basic positions
    K: FloatArray  # (m * count, m), Fortran order
    centre: FloatArray  # (m * count,) off + (lo + hi) / 2
    limit: FloatArray  # (m * count,) (hi - lo) / 2 + tol
    centre_of: FloatArray  # (count, m): the same per basis, contiguous
    limit_of: FloatArray  # (count, m)
    ambiguous: np.ndarray  # (count,) bool: a nonbasic reduced cost is zero (ties)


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


def _group(
    A: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    cols: np.ndarray,
    inv: FloatArray,
    uppers: np.ndarray,
    tol: float,
    ambiguous: np.ndarray,
) -> _Group:
    m = A.shape[0]
    count = len(cols)
    template = np.where(uppers, ub, lb)
    np.put_along_axis(template, cols, 0.0, axis=1)
    off = np.einsum("kij,kj->ki", inv, template @ A.T)  # B^{-1} A_N x_N
    lo, hi = lb[cols], ub[cols]
    K = np.asfortranarray(inv.transpose(1, 0, 2).reshape(m * count, m))
    centre_of = off + (lo + hi) / 2
    limit_of = (hi - lo) / 2 + tol
    return _Group(
        count,
        cols,
        inv,
        off,
        template,
        K,
        centre_of.T.ravel(),
        limit_of.T.ravel(),
        centre_of,
        limit_of,
        np.asarray(ambiguous, dtype=bool),
    )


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
        self._groups: list[_Group] = []
        self._fast = self._tabulate(problem, max_bases, cond_max, dual_tol)

    def _tabulate(
        self, problem: LP | QP, max_bases: int, cond_max: float, dual_tol: float
    ) -> bool:
        """Build the basis tables; False when the method does not apply."""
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
        ties = np.array([t for _, _, t in rows], dtype=bool)
        at_lower = ~uppers.any(axis=1)
        # bases with every nonbasic variable at its lower bound, grouped by dual vertex
        # y: a fitting one lies on a vertex maximising y.(b - A lb) (weak duality)
        low = index[at_lower]
        self._facets: list[_Group] = []
        self._Y = np.empty((0, m))
        if low.size:
            scale = max(1.0, float(np.abs(y[low]).max()))
            _, first, facet = np.unique(
                np.round(y[low] / scale, 9), axis=0, return_index=True, return_inverse=True
            )
            facet = facet.ravel()
            self._Y = y[low[first]]
            self._facets = [
                _group(
                    A,
                    lb,
                    ub,
                    cols[low[facet == f]],
                    inv[low[facet == f]],
                    uppers[at_lower][facet == f],
                    self._tol,
                    ties[at_lower][facet == f],
                )
                for f in range(len(first))
            ]
        self._Y_off = self._Y @ (A @ lb)
        if (~at_lower).any():
            sel = index[~at_lower]
            self._groups.append(
                _group(
                    A, lb, ub, cols[sel], inv[sel], uppers[~at_lower], self._tol, ties[~at_lower]
                )
            )
        self._ub0, self._lb0 = np.array(ub), np.array(lb)
        self._last = ((self._facets or self._groups)[0], 0)
        self._prev: tuple[FloatArray, FloatArray] | bool | None = None
        self._mid = (lb + ub) / 2
        self._half = (ub - lb) / 2 + self._tol
        self._misses = 0
        self.bases = len(index)
        return True

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if self._fast and changed & (self.COST | self.LB | self.B_UB | self.UB):
            same = np.array_equal(self.ub, self._ub0) and np.array_equal(self.lb, self._lb0)
            if changed & (self.COST | self.B_UB) or not same:
                self._fast = False  # the tables were built for the prepared c, lb, ub
        if self._fast:
            x = self._vertex(self.b_eq)
            if x is not None:
                return x, SolverStatus.OPTIMAL, 0, "optimal (explicit basis)"
        sol = self._fallback.solve(
            c=self.cost, b_eq=self.b_eq, b_ub=self.b_ub, lb=self.lb, ub=self.ub
        )
        x = None if sol.status is not SolverStatus.OPTIMAL else sol.x
        return x, sol.status, sol.iterations, f"{sol.raw_status} ({self._fallback.backend})"

    def solve_x(
        self, *, q: ArrayLike | None = None, b_eq: ArrayLike | None = None
    ) -> FloatArray | None:
        """The optimal vertex from the tables for a new ``b_eq``, else the generic solve."""
        if q is None and b_eq is not None:
            x = self.vertex(b_eq)  # type: ignore[arg-type]
            if x is not None:
                return x
        return super().solve_x(q=q, b_eq=b_eq)

    def vertex(self, b_eq: FloatArray) -> FloatArray | None:
        """The optimal vertex for a new ``b_eq`` from the tables only (None: not there).

        ``b_eq`` must be a float array of the right length (it is kept as the current
        right-hand side); a ``None`` answer leaves the fallback untouched, so
        :meth:`~thrustalloc.solvers.Prepared.solve` can then be called for the status.
        """
        if not self._fast:
            return None
        self.b_eq[...] = b_eq
        return self._vertex(b_eq)

    def reset(self) -> None:
        """Forget the previous basis and reset the fallback."""
        if self._fast:
            self._last = ((self._facets or self._groups)[0], 0)
            self._prev = None
            self._misses = 0
        self._fallback.reset()

    def _vertex(self, b: FloatArray) -> FloatArray | None:
        """The optimal vertex from the tables, or None when no tabulated basis fits."""
        # after two misses in a row the previous basis is tried only every 16th solve:
        # consecutive control demands share a basis, unrelated ones rarely do
        miss = self._misses
        if miss < 2 or miss % 16 == 0:
            prev = self._prev
            if prev is None:  # built on first reuse only
                prev = self._prev = self._affine(*self._last)
            if prev is not False:
                # x = E b + t over all n variables; nonbasic ones sit at their bounds,
                # so the basis fits when every variable is within its (slack) bounds
                E, t = prev
                x = E @ b
                x += t
                d = x - self._mid
                np.abs(d, out=d)
                if not np.count_nonzero(d > self._half):
                    self._misses = 0
                    return x
        self._misses = miss + 1
        found = self._search(b)
        if found is None:
            return None
        group, k, w = found
        self._last = (group, k)
        self._prev = None
        z = w - group.off[k]
        x = group.template[k].copy()
        x[group.cols[k]] = z
        return x

    def _affine(self, group: _Group, k: int) -> tuple[FloatArray, FloatArray] | bool:
        """``(E, t)`` with ``x = E b + t`` at basis ``k`` of ``group``; False for ties.

        A basis with ties may be one of several optimal vertices: it is then never
        reused, so the answer depends on ``b`` alone, not on the previous solve.
        """
        if group.ambiguous[k]:
            return False
        E = np.zeros((self.n, group.inv.shape[1]))
        E[group.cols[k]] = group.inv[k]
        t = group.template[k].copy()
        t[group.cols[k]] = -group.off[k]
        return E, t

    @staticmethod
    def _fit(group: _Group, b: FloatArray) -> tuple[int, FloatArray] | None:
        """The basis of ``group`` with the largest bound margin, if one fits."""
        g0 = group.K @ b
        g = g0 - group.centre
        np.abs(g, out=g)
        g -= group.limit
        worst = g.reshape(-1, group.count).max(axis=0)
        k = int(worst.argmin())
        if worst[k] > 0:
            return None
        return k, g0[k :: group.count]  # basis k's rows of the stacked product

    def _search(self, b: FloatArray) -> tuple[_Group, int, FloatArray] | None:
        """Search the tables: best dual vertices first, then the other assignments."""
        if self._facets:
            values = self._Y @ b
            values -= self._Y_off
            f = int(values.argmax())
            found = self._fit(self._facets[f], b)
            if found is not None:
                return self._facets[f], *found
            best = values[f]
            for g in np.flatnonzero(values >= best - 1e-10 * max(1.0, abs(best))):
                if g != f and (found := self._fit(self._facets[g], b)) is not None:
                    return self._facets[g], *found
        for group in self._groups:
            if (found := self._fit(group, b)) is not None:
                return group, *found
        return None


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
    ``b`` alone, never of the order of solves.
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

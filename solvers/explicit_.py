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

Dual feasibility does not depend on the bounds either, so new bounds
(:meth:`Prepared.set_bounds`) keep the tables valid: only the nonbasic offsets move.
They are recomputed lazily, for the previous basis and for each group of bases when
the search first reaches it after the change (two matrix-vector products per group;
for a 16-thruster layout and its 2688 bases about the cost of one search). Equal
bounds (a fixed variable) are allowed.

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

from .base import Backend, Prepared
from .problems import LP, QP, FloatArray, SolverStatus

__all__ = ["ExplicitBackend"]

#: Bases are enumerated in batches of this many (bounds the memory of preparation).
_BATCH = 20_000

#: A basis with more nonbasic variables of zero reduced cost than this is tabulated
#: with those variables at their lower bounds only (2**k assignments otherwise).
_MAX_FREE = 3


class _Group:
    """Bases evaluated together: ``K @ b`` must lie within ``limit`` of ``centre``.

    ``K`` holds every basis's ``B^{-1}`` stacked row ``j`` of basis ``k`` at
    ``j * count + k`` (Fortran order), so ``K @ b`` reshaped ``(m, count)`` has one
    basis per column and the bound test reduces along the short axis.

    With ``x_N`` the nonbasic values (lower or upper bounds as ``uppers`` says), the
    basic values are ``x_B = B^{-1} (b - A lb) + lb_B - W (ub - lb)`` with
    ``W = B^{-1} A diag(uppers)``; so ``lb_B <= x_B <= ub_B`` reads
    ``|K b - centre| <= limit`` with ``centre = K A lb + W (ub - lb) + (ub_B - lb_B)/2``
    and ``limit = (ub_B - lb_B)/2 + tol``. Both depend on the bounds only:
    :meth:`refresh` recomputes them (two matrix-vector products) when the bounds
    changed since they were last computed.
    """

    def __init__(
        self,
        A: FloatArray,
        cols: np.ndarray,
        inv: FloatArray,
        uppers: np.ndarray,
        tol: float,
    ) -> None:
        m = A.shape[0]
        self.count = count = len(cols)
        self.cols = cols  # (count, m) basic columns
        self.inv = inv  # (count, m, m)
        self.uppers = uppers  # (count, n) nonbasic at the upper bound
        self.K = np.asfortranarray(inv.transpose(1, 0, 2).reshape(m * count, m))
        self.cols_f = cols.T.ravel()  # basic column of each row of K
        if uppers.any():
            W = np.einsum("kij,jl->kil", inv, A) * uppers[:, None, :]  # (count, m, n)
            self.W: FloatArray | None = np.ascontiguousarray(
                W.transpose(1, 0, 2).reshape(m * count, -1)
            )
        else:
            self.W = None
        self.tol = tol
        self.version = -1
        self.centre = np.empty(m * count)
        self.limit = np.empty(m * count)

    def refresh(self, A_lb: FloatArray, span: FloatArray, version: int) -> None:
        """Recompute ``centre`` and ``limit`` for the bounds of ``version``."""
        half = 0.5 * span[self.cols_f]
        c = self.K @ A_lb
        if self.W is not None:
            c += self.W @ span
        c += half
        self.centre = c
        half += self.tol
        self.limit = half
        self.version = version


def _nonsingular_bases(A: FloatArray, cond_max: float) -> tuple[np.ndarray, FloatArray]:
    """Column sets and inverses of every basis of ``A`` with condition below ``cond_max``."""
    m, n = A.shape
    keep_cols, keep_inv = [], []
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
    if not keep_cols:
        return np.empty((0, m), np.intp), np.empty((0, m, m))
    return np.concatenate(keep_cols), np.concatenate(keep_inv)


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
        cols, inv = _nonsingular_bases(A, cond_max)
        if not len(cols):
            return False
        y = np.einsum("kji,kj->ki", inv, c[cols])  # B^{-T} c_B
        reduced = c[None, :] - y @ A
        tol = dual_tol * max(1.0, float(np.abs(c).max()))
        rows: list[tuple[int, np.ndarray]] = []
        for k in range(len(cols)):
            rows += [(k, u) for u in _assignments(reduced[k], cols[k], tol)]
        index = np.array([k for k, _ in rows], dtype=np.intp)
        uppers = np.array([u for _, u in rows])
        at_lower = ~uppers.any(axis=1)
        # bases with every nonbasic variable at its lower bound, grouped by dual vertex
        # y: a fitting one lies on a vertex maximising y.(b - A lb) (weak duality, for
        # any bounds)
        low = index[at_lower]
        self._A = A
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
                _Group(
                    A,
                    cols[low[facet == f]],
                    inv[low[facet == f]],
                    uppers[at_lower][facet == f],
                    self._tol,
                )
                for f in range(len(first))
            ]
        if (~at_lower).any():
            sel = index[~at_lower]
            self._groups.append(_Group(A, cols[sel], inv[sel], uppers[~at_lower], self._tol))
        self._version = 0
        self._bounds_changed()
        self._last = ((self._facets or self._groups)[0], 0)
        self._warm_key: tuple[int, int, int] = (-1, -1, -1)
        self._misses = 0
        self.bases = len(index)
        return True

    def _bounds_changed(self) -> None:
        """New bounds: what depends on them is recomputed lazily, group by group."""
        self._version += 1
        self._finite = bool(np.isfinite(self.lb).all() and np.isfinite(self.ub).all())
        self._A_lb = self._A @ self.lb
        self._span = self.ub - self.lb
        self._Y_off = self._Y @ self._A_lb

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if self._fast and changed & (self.COST | self.B_UB):
            self._fast = False  # the tables were built for the prepared c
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

    def _nonbasic(self, group: _Group, k: int) -> FloatArray:
        """Values of basis ``k``'s nonbasic variables (zeros at the basic ones)."""
        x = np.where(group.uppers[k], self.ub, self.lb)
        x[group.cols[k]] = 0.0
        return x

    def _vertex(self, b: FloatArray) -> FloatArray | None:
        """The optimal vertex from the tables, or None when no tabulated basis fits."""
        group, k = self._last
        # after two misses in a row the previous basis is tried only every 16th solve:
        # consecutive control demands share a basis, unrelated ones rarely do
        miss = self._misses
        hit = False
        if miss < 2 or miss % 16 == 0:
            key = (id(group), k, self._version)
            if key != self._warm_key:
                cols = group.cols[k]
                lo, hi = self.lb[cols], self.ub[cols]
                self._warm_off = group.inv[k] @ (self._A @ self._nonbasic(group, k))
                self._warm_centre = self._warm_off + 0.5 * (lo + hi)
                self._warm_limit = 0.5 * (hi - lo) + self._tol
                self._warm_key = key
            w = group.inv[k] @ b
            hit = not np.count_nonzero(np.abs(w - self._warm_centre) > self._warm_limit)
        self._misses = 0 if hit else miss + 1
        if hit:
            z = w - self._warm_off
        else:
            found = self._search(b)
            if found is None:
                return None
            group, k, w = found
            self._last = (group, k)
            x = self._nonbasic(group, k)
            z = w - group.inv[k] @ (self._A @ x)
            x[group.cols[k]] = z
            return x
        x = self._nonbasic(group, k)
        x[group.cols[k]] = z
        return x

    def _fit(self, group: _Group, b: FloatArray) -> tuple[int, FloatArray] | None:
        """The basis of ``group`` with the largest bound margin, if one fits."""
        if group.version != self._version:
            group.refresh(self._A_lb, self._span, self._version)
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
    200,000), ``cond_max`` (bases with a larger condition number are skipped, 1e10),
    ``dual_tol`` (1e-9, relative to ``max |c|``) and ``primal_tol`` (1e-12: how far a
    basic value may lie outside its bounds); any other setting goes to the fallback.
    """

    name = "explicit"
    kinds = frozenset({"lp"})
    requires = ("highspy",)  # the default fallback
    approximate: frozenset[str] = frozenset()
    install = "pip install highspy"
    defaults: ClassVar[dict[str, Any]] = {
        "fallback": "highs",
        "max_bases": 200_000,
        "cond_max": 1e10,
        "dual_tol": 1e-9,
        "primal_tol": 1e-12,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _ExplicitPrepared(self.name, problem, settings)

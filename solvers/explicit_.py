r"""Explicit LP backend: precomputed optimal bases, for LPs re-solved with a new ``b_eq``.

For ``min c'x  s.t.  A x = b,  lb <= x <= ub`` with ``A`` of full row rank ``m`` and
only ``b`` changing between solves, the dual feasibility of a basis does not depend on
``b``. Preparation shifts ``x = lb + z`` and enumerates every basis ``B`` (``m``
columns of ``A``) once, keeping those that are dual feasible,

.. math:: y_B = B^{-T} c_B, \qquad c - A^T y_B \ge 0 ,

together with ``B^{-1}``. By weak duality every such ``y_B`` bounds the optimum,
``y_B^T b' \le`` optimum with ``b' = b - A\,lb``, and the bound is attained by an
optimal basis. Any tabulated basis whose ``z_B = B^{-1} b'`` lies in
``[0, ub - lb]`` is primal and dual feasible, hence gives an exact optimal vertex (to
round-off); a solve tries the previous solve's basis, then evaluates all bases in one
matrix product and takes the one with the largest bound margin.

When no such basis exists (an upper bound is active at the optimum, or the LP is
infeasible) the solve is handed to an exact fallback backend (HiGHS by default),
prepared once and warm-started. The fallback also takes every problem the method does
not apply to: inequality rows, an infinite bound, ``A`` not of full row rank, more
than ``max_bases`` bases to enumerate, or a change of ``c``, ``lb`` or ``ub`` after
preparation.
"""

from __future__ import annotations

from itertools import combinations
from math import comb
from typing import Any, ClassVar

import numpy as np

from .base import Backend, Prepared
from .problems import LP, QP, FloatArray, SolverStatus

__all__ = ["ExplicitBackend"]

#: Bases are enumerated in batches of this many (bounds the memory of preparation).
_BATCH = 20_000


def _dual_feasible_bases(
    A: FloatArray, c: FloatArray, *, cond_max: float, dual_tol: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Every nonsingular, dual-feasible basis of ``min c'z, A z = b, z >= 0``.

    Returns
    -------
    cols : ndarray of int, shape (k, m)
        Column indices of each basis.
    inv : ndarray, shape (k, m, m)
        ``B^{-1}`` of each basis.
    y : ndarray, shape (k, m)
        Dual vector ``B^{-T} c_B`` of each basis.
    """
    m, n = A.shape
    scale = max(1.0, float(np.abs(c).max()))
    keep_cols, keep_inv, keep_y = [], [], []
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
        cols, B = cols[ok], B[ok]
        if not len(cols):
            continue
        inv = np.linalg.inv(B)
        y = np.einsum("kji,kj->ki", inv, c[cols])  # B^{-T} c_B
        reduced = c[None, :] - y @ A
        ok = reduced.min(axis=1) >= -dual_tol * scale
        keep_cols.append(cols[ok])
        keep_inv.append(inv[ok])
        keep_y.append(y[ok])
    if not keep_cols:
        return np.empty((0, m), np.intp), np.empty((0, m, m)), np.empty((0, m))
    return np.concatenate(keep_cols), np.concatenate(keep_inv), np.concatenate(keep_y)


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
        self._fallback_name = f"{backend}>{self._fallback.backend}"
        self._fast = self._tabulate(problem, max_bases, cond_max, dual_tol)

    def _tabulate(
        self, problem: LP | QP, max_bases: int, cond_max: float, dual_tol: float
    ) -> bool:
        """Build the tables of dual-feasible bases; False when the method does not apply."""
        if not isinstance(problem, LP) or problem.A_eq is None or problem.A_ub is not None:
            return False
        A, lb = problem.A_eq, problem.lb
        m, n = A.shape
        finite = np.isfinite(lb).all() and np.isfinite(problem.ub).all()
        if not finite or m > n or comb(n, m) > max_bases:
            return False
        if np.linalg.matrix_rank(A) < m:
            return False
        cols, inv, _ = _dual_feasible_bases(A, problem.c, cond_max=cond_max, dual_tol=dual_tol)
        if not len(cols):
            return False
        k = len(cols)
        self._cols = cols
        self._inv = inv
        self._K = inv.reshape(k * m, m)  # all bases at once: z = K @ b
        # basis j is primal feasible iff |z - half| <= half + tol on each of its rows
        self._half = ((problem.ub - lb)[cols] / 2).ravel()
        self._limit = self._half + self._tol
        self._ub0 = np.array(problem.ub)
        self._lb0 = np.array(lb)
        self._Alb = A @ lb
        self._k, self._m = k, m
        self._last = 0
        self.bases = k
        return True

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if self._fast and changed & (self.COST | self.LB | self.B_UB | self.UB):
            if changed & (self.COST | self.LB | self.B_UB) or not np.array_equal(
                self.ub, self._ub0
            ):
                self._fast = False  # the tables were built for the prepared c, lb, ub
        if self._fast:
            x = self._vertex()
            if x is not None:
                return x, SolverStatus.OPTIMAL, 0, "optimal (explicit basis)"
        sol = self._fallback.solve(
            c=self.cost, b_eq=self.b_eq, b_ub=self.b_ub, lb=self.lb, ub=self.ub
        )
        x = None if sol.status is not SolverStatus.OPTIMAL else sol.x
        return x, sol.status, sol.iterations, f"{sol.raw_status} ({self._fallback.backend})"

    def _vertex(self) -> FloatArray | None:
        """The optimal vertex from the tables, or None when no basis is primal feasible.

        Every tabulated basis is dual feasible, so any basis whose basic values lie
        within their bounds is optimal. The previous solve's basis is tried first
        (consecutive control demands are close); otherwise all bases are evaluated at
        once and the one with the largest bound margin is taken.
        """
        b = self.b_eq - self._Alb
        m, k = self._m, self._last
        rows = slice(k * m, k * m + m)
        z = self._inv[k] @ b
        if (np.abs(z - self._half[rows]) > self._limit[rows]).any():
            g = self._K @ b
            g -= self._half
            np.abs(g, out=g)
            g -= self._limit
            worst = g.reshape(self._k, m).max(axis=1)
            k = int(worst.argmin())
            if worst[k] > 0:
                return None
            self._last = k
            z = self._inv[k] @ b
        x = self._lb0.copy()
        x[self._cols[k]] += z
        return x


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

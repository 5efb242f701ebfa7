"""qpsolvers backends: one backend per QP solver reachable through qpsolvers.

Names are ``"qpsolvers:<solver>"`` (``"qpsolvers:quadprog"``, ``"qpsolvers:daqp"``,
...).  qpsolvers has no persistent solver object, so the hot path is
``qpsolvers.solve_problem`` on a :class:`qpsolvers.Problem` built once whose vectors
are updated in place; the previous ``x`` is passed as ``initvals`` to the solvers
that use it.  qpsolvers solves QPs only (no LP entry point), so these backends have
``kinds == {"qp"}``.  qpsolvers only reports whether a solution was found, so a
failed solve is ``FAILED`` (never ``INFEASIBLE``); warnings the solvers emit on
failure are captured into ``Solution.raw_status``.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .base import Backend, Prepared
from .problems import LP, QP, FloatArray, SolverStatus
from .registry import register

__all__ = ["QpsolversBackend", "backends"]

# solvers that stop with x far from the minimiser of ill-conditioned QPs (measured on
# P = D'D + 1e-6 I, rank(D) = 6: interior point x to sqrt(tol / lambda_min), HiGHS' QP
# solver up to 0.2 of the bound range off) although their objective has converged
_ILL_X = frozenset({"clarabel", "highs", "cvxopt", "ecos", "piqp"})

# solver -> (module it needs, pip package, wants sparse matrices, uses initvals,
#            approximate, default settings)
_SOLVERS: dict[str, tuple[str, str, bool, bool, bool, dict[str, Any]]] = {
    "quadprog": ("quadprog", "quadprog", False, False, False, {}),
    "daqp": ("daqp", "daqp", False, True, False, {"primal_tol": 1e-9}),
    "clarabel": (
        "clarabel",
        "clarabel",
        True,
        False,
        False,
        {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    ),
    "highs": (
        "highspy",
        "highspy",
        True,
        False,
        False,
        # the iteration cap stops the rare cycling of HiGHS' QP solver (see highs_.py)
        {
            "primal_feasibility_tolerance": 1e-9,
            "dual_feasibility_tolerance": 1e-9,
            "qp_iteration_limit": 5000,
            "time_limit": 10.0,
        },
    ),
    "osqp": (
        "osqp",
        "osqp",
        True,
        True,
        True,
        {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 100000},
    ),
    "proxqp": ("proxsuite", "proxsuite", False, True, False, {"eps_abs": 1e-10}),
    "piqp": ("piqp", "piqp", False, False, False, {}),
    "cvxopt": ("cvxopt", "cvxopt", False, False, False, {}),
    "ecos": ("ecos", "ecos", False, False, False, {}),
    "scs": ("scs", "scs", True, False, True, {"eps_abs": 1e-9, "eps_rel": 1e-9}),
}


class _QpsolversPrepared(Prepared):
    def __init__(
        self,
        backend: str,
        solver: str,
        problem: QP,
        sparse_mats: bool,
        warm: bool,
        settings: dict[str, Any],
    ) -> None:
        import qpsolvers

        super().__init__(backend, problem)
        P, A, G = np.array(problem.P), problem.A_eq, problem.A_ub
        if sparse_mats:
            from scipy import sparse

            P = sparse.csc_matrix(P)
            A = None if A is None else sparse.csc_matrix(A)
            G = None if G is None else sparse.csc_matrix(G)
        else:
            A = None if A is None else np.array(A)
            G = None if G is None else np.array(G)
        # the Problem holds our buffers: updating them updates the problem
        self._qp = qpsolvers.Problem(P, self.cost, G, self.b_ub, A, self.b_eq, self.lb, self.ub)
        self._solve_problem = qpsolvers.solve_problem
        self._solver = solver
        self._warm = warm
        self._x0: FloatArray | None = None
        self._settings = settings

    def _solve(self, _changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        # the qpsolvers Problem holds the buffers: every solve reads all of them
        fixed = self.lb == self.ub
        qp, x0 = self._qp, self._x0 if self._warm else None
        if fixed.any():  # solvers such as quadprog fail on equal bounds: solve without them
            qp, x0 = self._reduced(fixed), None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sol = self._solve_problem(qp, self._solver, initvals=x0, **self._settings)
        raw = "found" if sol.found else "not found"
        if caught:
            raw += "; " + "; ".join(str(w.message) for w in caught)
        if not sol.found or sol.x is None:
            self._x0 = None
            return None, SolverStatus.FAILED, -1, raw
        x = np.array(sol.x, dtype=float)
        if fixed.any():
            full = np.array(self.lb)
            full[~fixed] = x
            x = full
        self._x0 = x
        return x, SolverStatus.OPTIMAL, -1, raw

    def _reduced(self, fixed: np.ndarray) -> Any:
        """The problem in the free variables, with the fixed ones at their bound."""
        import qpsolvers

        free = ~fixed
        xf = self.lb[fixed]
        P = np.asarray(self.problem.P)
        q = self.cost[free] + P[np.ix_(free, fixed)] @ xf
        args: list[Any] = []
        for a, b in ((self.problem.A_ub, self.b_ub), (self.problem.A_eq, self.b_eq)):
            if a is None:
                args += [None, None]
            else:
                args += [np.array(a[:, free]), b - a[:, fixed] @ xf]
        G, h, A, b = args
        return qpsolvers.Problem(
            P[np.ix_(free, free)], q, G, h, A, b, self.lb[free], self.ub[free]
        )


class QpsolversBackend(Backend):
    """A QP solver reached through qpsolvers (QP only).

    Parameters
    ----------
    solver : str
        qpsolvers' name of the solver.

    Notes
    -----
    ``qpsolvers:osqp`` and ``qpsolvers:scs`` are approximate (first-order methods,
    see :class:`~thrustalloc.solvers.osqp_.OsqpBackend`); the others are exact at
    the default settings given here on well-scaled problems, except that interior
    point solvers (clarabel, cvxopt, ecos, piqp) determine ``x`` of ill-conditioned
    QPs only to about ``sqrt(tol / lambda_min(P))``.  The hot path is slow (qpsolvers
    converts the problem and builds the solver on every call).
    """

    def __init__(self, solver: str) -> None:
        module, pip_name, sparse_mats, warm, approximate, defaults = _SOLVERS[solver]
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.kinds = frozenset({"qp"})
        self.requires = ("qpsolvers", module, "scipy") if sparse_mats else ("qpsolvers", module)
        self.approximate = frozenset({"qp"}) if approximate or solver in _ILL_X else frozenset()
        self.install = f"pip install qpsolvers {pip_name}"
        self.defaults = dict(defaults)
        self._sparse = sparse_mats
        self._warm = warm

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        assert isinstance(problem, QP)
        return _QpsolversPrepared(
            self.name, self.solver, problem, self._sparse, self._warm, settings
        )


def backends() -> list[QpsolversBackend]:
    """Return one backend per solver qpsolvers can reach (installed or not).

    Returns
    -------
    list of QpsolversBackend
        In the order of the module's solver table.
    """
    return [QpsolversBackend(s) for s in _SOLVERS]


register(*backends())

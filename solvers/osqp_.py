"""OSQP backend: operator-splitting (ADMM) QP solver, also used for LPs.

The constraints are stacked as ``l <= [I; A_eq; A_ub] x <= u``; the solver is set up
once per prepared problem, then only ``OSQP.update(q=..., l=..., u=...)`` is called
and the previous primal/dual iterate is the warm start (``warm_starting=True``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .base import Backend, Prepared
from .certified import polish_setting, polished
from .problems import LP, QP, FloatArray, SolverStatus, stack_rows
from .registry import register

__all__ = ["OsqpBackend"]


class _OsqpPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        import osqp
        from scipy import sparse

        super().__init__(backend, problem)
        n = problem.n
        A, m_eq, m_ub = stack_rows(problem)
        self._m_eq = m_eq
        A_all = sparse.vstack([sparse.eye(n, format="csc"), sparse.csc_matrix(A)], format="csc")
        self._l = np.empty(n + m_eq + m_ub)
        self._u = np.empty(n + m_eq + m_ub)
        self._fill_bounds()
        P = (
            sparse.csc_matrix((n, n))
            if isinstance(problem, LP)
            else sparse.triu(sparse.csc_matrix(problem.P), format="csc")
        )
        settings = dict(settings)
        self._polish = polish_setting(settings, problem)
        solver = osqp.OSQP()
        solver.setup(P, self.cost.copy(), A_all, self._l.copy(), self._u.copy(), **settings)
        self._solver = solver
        st = osqp.SolverStatus
        self._status = {
            int(st.OSQP_SOLVED): SolverStatus.OPTIMAL,
            int(st.OSQP_PRIMAL_INFEASIBLE): SolverStatus.INFEASIBLE,
            int(st.OSQP_PRIMAL_INFEASIBLE_INACCURATE): SolverStatus.INFEASIBLE,
            int(st.OSQP_DUAL_INFEASIBLE): SolverStatus.UNBOUNDED,
            int(st.OSQP_DUAL_INFEASIBLE_INACCURATE): SolverStatus.UNBOUNDED,
        }
        # statuses after which the iterate is still a usable (if inaccurate) point
        self._keep_x = {int(st.OSQP_SOLVED_INACCURATE), int(st.OSQP_MAX_ITER_REACHED)}

    def _fill_bounds(self) -> None:
        n, m_eq = self.n, self._m_eq
        self._l[:n] = self.lb
        self._u[:n] = self.ub
        if self.b_eq is not None:
            self._l[n : n + m_eq] = self.b_eq
            self._u[n : n + m_eq] = self.b_eq
        if self.b_ub is not None:
            self._l[n + m_eq :] = -np.inf
            self._u[n + m_eq :] = self.b_ub

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        solver = self._solver
        if changed & 30:
            self._fill_bounds()
            if changed & 1:
                solver.update(q=self.cost, l=self._l, u=self._u)
            else:
                solver.update(l=self._l, u=self._u)
        elif changed & 1:
            solver.update(q=self.cost)
        res = solver.solve(raise_error=False)
        info = res.info
        code = int(info.status_val)
        status = self._status.get(code, SolverStatus.FAILED)
        x = None
        if status is SolverStatus.OPTIMAL or code in self._keep_x:
            x = np.array(res.x, dtype=float)
            if not np.all(np.isfinite(x)):
                x = None
        x, status, raw = polished(self, self._polish, x, status, str(info.status))
        return x, status, int(info.iter), raw


class OsqpBackend(Backend):
    """OSQP, first-order ADMM solver with solution polishing (LP and QP).

    ADMM converges linearly at best, so even with ``eps_abs = eps_rel = 1e-9`` and
    OSQP's own polishing the point can be far from the minimiser on ill-conditioned
    QPs (up to 5.4e-2 of the bound range on the ``qp`` allocator's problem, ``P`` with ten
    eigenvalues of order 1e-6) while the objective looks converged. QPs without
    inequality rows are exact all the same: OSQP's answer is the starting guess of the
    solver-neutral KKT polish (:mod:`thrustalloc.solvers.polish`), whose answer is
    returned only when its certificate bounds ``|x - x*|`` by 1e-7, also after
    ``solved inaccurate`` or ``maximum iterations reached``; else OSQP's own answer is
    returned, with ``raw_status`` saying it is approximate (``kkt_polish=False``
    always returns OSQP's own). A status ``solved inaccurate`` or ``maximum iterations
    reached`` left uncertified is reported as ``FAILED`` with the last iterate as ``x``.
    Labelled approximate for LPs: OSQP's polishing fails (silently falling back to the
    ADMM iterate) on degenerate LPs, and there is nothing to certify an LP with.
    """

    name = "osqp"
    kinds = frozenset({"lp", "qp"})
    requires = ("osqp", "scipy")
    approximate = frozenset({"lp"})
    install = "pip install osqp"
    defaults: ClassVar[dict[str, Any]] = {
        "verbose": False,
        "eps_abs": 1e-9,
        "eps_rel": 1e-9,
        "eps_prim_inf": 1e-9,
        "eps_dual_inf": 1e-9,
        "polishing": True,
        "polish_refine_iter": 10,
        "max_iter": 20000,
        "warm_starting": True,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _OsqpPrepared(self.name, problem, settings)


register(OsqpBackend())

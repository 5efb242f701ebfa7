"""Clarabel backend: primal-dual interior-point conic solver (LP and QP).

Constraints are written in Clarabel's form ``A x + s = b, s in K`` with a zero cone
for the equality rows and a non-negative cone for the inequality rows and for the
bounds that are finite at preparation.  The solver is built once; each solve pushes
the new vectors with ``DefaultSolver.update(q=..., b=...)`` (Clarabel >= 0.9; the
problem is rebuilt only on older versions).  Interior-point methods cannot warm start,
so every solve starts from Clarabel's own initial point.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from thrustalloc.errors import BackendError

from .base import Backend, Prepared
from .certified import polish_setting, polished
from .problems import LP, QP, FloatArray, SolverStatus, stack_rows
from .registry import register

__all__ = ["ClarabelBackend"]

_STATUS = {
    "Solved": SolverStatus.OPTIMAL,
    "PrimalInfeasible": SolverStatus.INFEASIBLE,
    "DualInfeasible": SolverStatus.UNBOUNDED,
}


class _ClarabelPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        import clarabel
        from scipy import sparse

        super().__init__(backend, problem)
        n = problem.n
        A, m_eq, m_ub = stack_rows(problem)
        self._m_eq, self._m_ub = m_eq, m_ub
        self._fin_lb = np.isfinite(self.lb)
        self._fin_ub = np.isfinite(self.ub)
        self._iub = np.flatnonzero(self._fin_ub)
        self._ilb = np.flatnonzero(self._fin_lb)
        eye = np.eye(n)
        rows = np.vstack([A, eye[self._iub], -eye[self._ilb]])
        self._b = np.empty(rows.shape[0])
        self._fill_b()
        self._A = sparse.csc_matrix(rows)
        self._Pm = (
            sparse.csc_matrix((n, n))
            if isinstance(problem, LP)
            else sparse.triu(sparse.csc_matrix(problem.P), format="csc")
        )
        settings = dict(settings)
        self._polish = polish_setting(settings, problem)
        cones = []
        if m_eq:
            cones.append(clarabel.ZeroConeT(m_eq))
        n_ineq = m_ub + self._iub.size + self._ilb.size
        if n_ineq:
            cones.append(clarabel.NonnegativeConeT(n_ineq))
        self._cones = cones
        opts = clarabel.DefaultSettings()
        for k, v in settings.items():
            if not hasattr(opts, k):
                raise BackendError(f"{backend}: unknown setting {k!r}")
            setattr(opts, k, v)
        self._settings = opts
        self._clarabel = clarabel
        self._solver = clarabel.DefaultSolver(
            self._Pm, self.cost.copy(), self._A, self._b.copy(), cones, opts
        )
        self._can_update = hasattr(self._solver, "update") and bool(
            getattr(self._solver, "is_data_update_allowed", lambda: False)()
        )

    def _fill_b(self) -> None:
        m_eq, m_ub = self._m_eq, self._m_ub
        b = self._b
        if self.b_eq is not None:
            b[:m_eq] = self.b_eq
        if self.b_ub is not None:
            b[m_eq : m_eq + m_ub] = self.b_ub
        k = m_eq + m_ub
        b[k : k + self._iub.size] = self.ub[self._iub]
        b[k + self._iub.size :] = -self.lb[self._ilb]

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if changed & 24:
            self._check_structure(self._fin_lb, self._fin_ub)
        if changed & 30:
            self._fill_b()
        if changed:
            if self._can_update:
                if changed & 1 and changed & 30:
                    self._solver.update(q=self.cost, b=self._b)
                elif changed & 1:
                    self._solver.update(q=self.cost)
                else:
                    self._solver.update(b=self._b)
            else:  # clarabel < 0.9: no data updates, rebuild the solver
                self._solver = self._clarabel.DefaultSolver(
                    self._Pm,
                    self.cost.copy(),
                    self._A,
                    self._b.copy(),
                    self._cones,
                    self._settings,
                )
        sol = self._solver.solve()
        raw = str(sol.status)
        status = _STATUS.get(raw, SolverStatus.FAILED)
        iters = int(sol.iterations)
        x = None
        if status is SolverStatus.OPTIMAL or raw in ("AlmostSolved", "MaxIterations"):
            x = np.array(sol.x, dtype=float)
            x = x if np.all(np.isfinite(x)) else None
        x, status, raw = polished(self, self._polish, x, status, raw)
        return x, status, iters, raw


class ClarabelBackend(Backend):
    """Clarabel, primal-dual interior-point method (LP and QP).

    Defaults tighten the gap and feasibility tolerances to 1e-10, which gives LP
    objectives to about 1e-10 relative.  ``AlmostSolved`` is reported as ``FAILED``
    (with its ``x``).  An interior-point method converges to the *analytic centre* of
    the optimal face, so on degenerate problems with non-unique minimisers it returns
    a different (equally optimal) ``x`` than a vertex method, and on ill-conditioned
    QPs ``x`` is only determined to about ``sqrt(tol / lambda_min(P))``.

    QPs without inequality rows are exact: Clarabel's answer (``x`` off by up to 2.7e-2
    of the bound range on the ``qp`` allocator's problem, whose ``P`` has ten
    eigenvalues of order 1e-6) is the starting guess of the solver-neutral KKT polish
    (:mod:`thrustalloc.solvers.polish`), whose answer is returned only when its
    certificate bounds ``|x - x*|`` by 1e-7; else Clarabel's own answer is returned,
    with ``raw_status`` saying it is approximate (``kkt_polish=False`` always returns
    Clarabel's own). Labelled approximate for LPs: objectives agree to 1e-10 on a
    single LP, but a lexicographic pair (least fuel subject to an error bound found by
    a first LP) inherits the first LP's error times the bound's multiplier: up to 2e-7
    relative, measured on the ``lp`` allocator's saturated demands; tighter tolerances
    (1e-12) made it worse (the solver stops short of them).
    """

    name = "clarabel"
    kinds = frozenset({"lp", "qp"})
    requires = ("clarabel", "scipy")
    approximate = frozenset({"lp"})
    install = "pip install clarabel"
    defaults: ClassVar[dict[str, Any]] = {
        "verbose": False,
        "tol_gap_abs": 1e-10,
        "tol_gap_rel": 1e-10,
        "tol_feas": 1e-10,
        "tol_ktratio": 1e-8,
        "presolve_enable": False,
        "max_iter": 200,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _ClarabelPrepared(self.name, problem, settings)


register(ClarabelBackend())

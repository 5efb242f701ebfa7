"""cvxpy backends: any cvxpy solver by name, ``"cvxpy:<SOLVER>"``.

The problem is built once with cvxpy :class:`~cvxpy.Parameter` objects for every
vector (cost, right-hand sides, the bounds finite at preparation) so that it is DPP:
cvxpy canonicalises it on the first solve and afterwards only the parameter values
are assigned and the cached reduction is re-applied.  The cvxpy hot path still costs
about a millisecond (compilation of the parameter values plus the solver's own setup),
so these backends are for cross-checking, not for the control loop.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .base import Backend, Prepared
from .problems import LP, QP, FloatArray, SolverStatus
from .registry import register, register_family

__all__ = ["CvxpyBackend", "backends"]

_LPQP = frozenset({"lp", "qp"})
# SOLVER -> (module it needs, pip package, kinds, approximate, default settings)
_SOLVERS: dict[str, tuple[str, str, frozenset[str], bool, dict[str, Any]]] = {
    "CLARABEL": (
        "clarabel",
        "clarabel",
        _LPQP,
        False,
        {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "tol_ktratio": 1e-8},
    ),
    "HIGHS": (
        "highspy",
        "highspy",
        _LPQP,
        False,
        # the caps stop the rare endless cycling of HiGHS' QP solver (see highs_.py)
        {
            "primal_feasibility_tolerance": 1e-9,
            "dual_feasibility_tolerance": 1e-9,
            "qp_iteration_limit": 5000,
            "time_limit": 10.0,
        },
    ),
    "DAQP": ("daqp", "daqp", _LPQP, False, {"primal_tol": 1e-9}),
    "OSQP": (
        "osqp",
        "osqp",
        _LPQP,
        True,
        {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 100000},
    ),
    "SCIPY": ("scipy", "scipy", frozenset({"lp"}), False, {"scipy_options": {"method": "highs"}}),
    "ECOS": ("ecos", "ecos", _LPQP, False, {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10}),
    "SCS": ("scs", "scs", _LPQP, True, {"eps_abs": 1e-9, "eps_rel": 1e-9}),
}

_STATUS = {
    "optimal": SolverStatus.OPTIMAL,
    "infeasible": SolverStatus.INFEASIBLE,
    "unbounded": SolverStatus.UNBOUNDED,
}


class _CvxpyPrepared(Prepared):
    def __init__(
        self, backend: str, solver: str, problem: LP | QP, settings: dict[str, Any]
    ) -> None:
        import cvxpy as cp

        super().__init__(backend, problem)
        n = problem.n
        x = cp.Variable(n)
        self._x = x
        self._cost = cp.Parameter(n, value=self.cost)
        if isinstance(problem, LP):
            objective = self._cost @ x
        else:
            objective = 0.5 * cp.quad_form(x, cp.psd_wrap(np.array(problem.P))) + self._cost @ x
        cons = []
        self._beq = self._bub = None
        if problem.A_eq is not None:
            self._beq = cp.Parameter(problem.m_eq, value=self.b_eq)
            cons.append(np.array(problem.A_eq) @ x == self._beq)
        if problem.A_ub is not None:
            self._bub = cp.Parameter(problem.m_ub, value=self.b_ub)
            cons.append(np.array(problem.A_ub) @ x <= self._bub)
        self._fin_lb = np.isfinite(self.lb)
        self._fin_ub = np.isfinite(self.ub)
        self._ilb = np.flatnonzero(self._fin_lb)
        self._iub = np.flatnonzero(self._fin_ub)
        self._plb = self._pub = None
        if self._ilb.size:
            self._plb = cp.Parameter(self._ilb.size, value=self.lb[self._ilb])
            cons.append(x[self._ilb] >= self._plb)
        if self._iub.size:
            self._pub = cp.Parameter(self._iub.size, value=self.ub[self._iub])
            cons.append(x[self._iub] <= self._pub)
        self._prob = cp.Problem(cp.Minimize(objective), cons)
        if not self._prob.is_dpp():  # pragma: no cover - the construction above is DPP
            raise RuntimeError("cvxpy problem is not DPP")
        self._solver = solver
        self._settings = settings

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if changed & 1:
            self._cost.value = self.cost
        if changed & 2:
            self._beq.value = self.b_eq
        if changed & 4:
            self._bub.value = self.b_ub
        if changed & 24:
            self._check_structure(self._fin_lb, self._fin_ub)
            if self._plb is not None:
                self._plb.value = self.lb[self._ilb]
            if self._pub is not None:
                self._pub.value = self.ub[self._iub]
        prob = self._prob
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            prob.solve(solver=self._solver, warm_start=True, **self._settings)
        raw = str(prob.status)
        if caught:
            raw += "; " + "; ".join(str(w.message) for w in caught)
        status = _STATUS.get(str(prob.status), SolverStatus.FAILED)
        stats = prob.solver_stats
        iters = -1 if stats is None or stats.num_iters is None else int(stats.num_iters)
        value = self._x.value
        if value is None or status in (SolverStatus.INFEASIBLE, SolverStatus.UNBOUNDED):
            return None, status, iters, raw
        x = np.array(value, dtype=float)
        return (x if np.all(np.isfinite(x)) else None), status, iters, raw


class CvxpyBackend(Backend):
    """A solver reached through cvxpy (``"cvxpy:<SOLVER>"``).

    Parameters
    ----------
    solver : str
        cvxpy's solver name (``"CLARABEL"``, ``"HIGHS"``, ...).  Solvers outside the
        module's table are accepted too (LP and QP, no default settings).

    Notes
    -----
    ``cvxpy:OSQP`` and ``cvxpy:SCS`` are approximate (first-order methods, see
    :class:`~thrustalloc.solvers.osqp_.OsqpBackend`).  ``*_inaccurate`` statuses are
    reported as ``FAILED`` (with their ``x``).
    """

    def __init__(self, solver: str) -> None:
        module, pip_name, kinds, approximate, defaults = _SOLVERS.get(
            solver, ("cvxpy", "cvxpy", _LPQP, False, {})
        )
        self.solver = solver
        self.name = f"cvxpy:{solver}"
        self.kinds = kinds
        self.requires = ("cvxpy", module)
        if approximate:
            self.approximate = kinds
        elif solver in ("CLARABEL", "ECOS"):
            # interior point: see clarabel_.ClarabelBackend for both kinds
            self.approximate = kinds
        elif solver == "HIGHS":
            # ill-conditioned QPs: x far from the minimiser (see highs_.HighsBackend)
            self.approximate = kinds & frozenset({"qp"})
        elif solver == "DAQP":
            # proximal-point LPs: see daqp_.DaqpBackend
            self.approximate = kinds & frozenset({"lp"})
        else:
            self.approximate = frozenset()
        self.install = (
            f"pip install cvxpy {pip_name}"
            if pip_name != "cvxpy"
            else (f"pip install cvxpy (and the {solver} solver)")
        )
        self.defaults = dict(defaults)

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _CvxpyPrepared(self.name, self.solver, problem, settings)


def backends() -> list[CvxpyBackend]:
    """Return one backend per solver of the module's table (installed or not).

    Returns
    -------
    list of CvxpyBackend
        In the table's order.
    """
    return [CvxpyBackend(s) for s in _SOLVERS]


def installed_solver(solver: str) -> CvxpyBackend | None:
    """Return a backend for a cvxpy solver outside the table, if cvxpy has it.

    This imports cvxpy, so it is only called for names the table does not know.

    Parameters
    ----------
    solver : str
        cvxpy's solver name.

    Returns
    -------
    CvxpyBackend or None
        None when cvxpy is missing or does not list the solver as installed.
    """
    from .base import module_available

    if not module_available("cvxpy"):
        return None
    import cvxpy as cp

    return CvxpyBackend(solver) if solver in cp.installed_solvers() else None


def _installed_by_name(solver: str) -> CvxpyBackend | None:
    """``cvxpy:<SOLVER>`` outside the table: cvxpy's upper-case solver names only."""
    return installed_solver(solver) if solver and solver == solver.upper() else None


register(*backends())
register_family("cvxpy:", _installed_by_name)

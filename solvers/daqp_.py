"""DAQP backend: dense dual active-set QP solver, also used for LPs.

DAQP (https://github.com/darnstrom/daqp) solves
``min 0.5 x'Hx + f'x  s.t.  blower <= [I; A] x <= bupper`` with a dual active-set
method.  The wrapper keeps one :class:`daqp.Model` workspace per prepared problem and
only calls ``Model.update`` with the new vectors, so the active set of the previous
solve is the warm start of the next one.  LPs are solved with a zero Hessian, which
DAQP handles with proximal-point iterations (``eps_prox``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.errors import BackendError

from .base import Backend, Prepared
from .problems import LP, QP, FloatArray, SolverStatus, stack_rows
from .registry import register

__all__ = ["DaqpBackend"]

_STATUS = {
    1: SolverStatus.OPTIMAL,
    2: SolverStatus.OPTIMAL,  # "soft optimal": only differs with soft constraints
    -1: SolverStatus.INFEASIBLE,
    -3: SolverStatus.UNBOUNDED,
}
_RAW = {
    1: "optimal",
    2: "soft_optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "nonconvex",
    -6: "overdetermined_initial_active_set",
}
_SENSE_EQ = 5

#: Relative tightening of an LP's variable bounds (see :class:`DaqpBackend`).
_LP_BOUND_MARGIN = 1e-9


class _DaqpPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        super().__init__(backend, problem)
        n = problem.n
        A, m_eq, m_ub = stack_rows(problem)
        self._m_eq, self._m_ub = m_eq, m_ub
        settings = dict(settings)
        margin = float(settings.pop("lp_bound_margin", _LP_BOUND_MARGIN))
        self._margin = margin if isinstance(problem, LP) else 0.0
        self._bu = np.empty(n + m_eq + m_ub)
        self._bl = np.empty(n + m_eq + m_ub)
        self._fill_bounds()
        self._sense0 = np.zeros(n + m_eq + m_ub, dtype=np.int32)
        self._sense0[n : n + m_eq] = _SENSE_EQ
        self._H = np.zeros((n, n)) if isinstance(problem, LP) else np.array(problem.P)
        self._A = A
        self._settings = settings
        self._model = self._setup()
        self._reset = False
        #: Iterations of the last :meth:`solve_x`.
        self.iterations = -1

    def _setup(self) -> Any:
        """A fresh DAQP workspace for the problem and the current vectors."""
        import daqp

        model = daqp.Model()
        known = set(model.settings)
        unknown = sorted(set(self._settings) - known)
        if unknown:
            raise BackendError(
                f"{self.backend}: unknown settings {unknown}; known: {sorted(known)}"
            )
        flag, _ = model.setup(
            self._H, self.cost.copy(), self._A, self._bu, self._bl, self._sense0.copy()
        )
        if flag < 0:
            raise BackendError(f"{self.backend}: setup failed with exit flag {flag}")
        if self._settings:
            model.settings = self._settings
        return model

    def solve_x(
        self, *, q: ArrayLike | None = None, b_eq: ArrayLike | None = None
    ) -> FloatArray | None:
        """A new QP cost only: update DAQP's linear term and solve, nothing else.

        ``q`` may be :attr:`cost` itself, written in place by the caller (no copy).
        """
        if q is None or b_eq is not None or self.kind != "qp" or self._reset or self._pending:
            return super().solve_x(q=q, b_eq=b_eq)
        if q is not self.cost:
            np.copyto(self.cost, q, casting="unsafe")
        self._cost_now = None  # the snapshot of solve() is stale now
        model = self._model
        model.update(f=self.cost)
        x, _, flag, info = model.solve()
        self.iterations = info["iterations"]
        if flag != 1 and flag != 2:
            self._reset = flag < 0  # as solve() does: start the next one cold
            return None
        return x

    def reset(self) -> None:
        """Rebuild the workspace: nothing of a bad solve survives into the next one."""
        self._fill_bounds()
        self._model = self._setup()
        self._reset = False

    def _fill_bounds(self, changed: int = 30) -> None:
        n, m_eq = self.n, self._m_eq
        if changed & 24:
            lb, ub = self.lb, self.ub
            if self._margin:
                # tighten finite variable bounds by margin * range (see DaqpBackend)
                span = np.where(np.isfinite(ub - lb), ub - lb, 0.0)
                lb = lb + self._margin * span
                ub = ub - self._margin * span
            self._bu[:n] = ub
            self._bl[:n] = lb
        if changed & 2 and self.b_eq is not None:
            self._bu[n : n + m_eq] = self.b_eq
            self._bl[n : n + m_eq] = self.b_eq
        if changed & 4 and self.b_ub is not None:
            self._bu[n + m_eq :] = self.b_ub
            self._bl[n + m_eq :] = -np.inf

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        model = self._model
        if changed & 30:
            self._fill_bounds(changed)
            if self._reset:
                model.update(bupper=self._bu, blower=self._bl, sense=self._sense0)
            else:
                model.update(bupper=self._bu, blower=self._bl)
        elif self._reset:
            model.update(sense=self._sense0)
        if changed & 1:
            model.update(f=self.cost)
        x, _, flag, info = model.solve()
        # a failed solve leaves a meaningless active set: start the next one cold
        self._reset = flag < 0
        status = _STATUS.get(flag, SolverStatus.FAILED)
        raw = _RAW.get(flag, str(flag))
        if status is not SolverStatus.OPTIMAL:
            return None, status, info["iterations"], raw
        return x, status, info["iterations"], raw


class DaqpBackend(Backend):
    """DAQP, dual active-set method (QP exact; LP approximate, see below).

    An active-set method ends on a vertex of the optimal face, so the QP minimiser is
    returned to round-off even when ``P`` is badly conditioned. LPs are solved with a
    zero Hessian and proximal-point iterations. Defaults tighten ``primal_tol`` to
    1e-9 so bounds and equalities hold to that level.

    DAQP's proximal-point LP iterations end with variables up to about 1e-9 of the
    bound range outside their bounds, whatever ``primal_tol`` (measured on 400 random
    16-variable LPs). For LPs the backend therefore hands DAQP variable bounds
    tightened by ``lp_bound_margin`` (default 1e-9) times each bound's range, so the
    returned ``x`` lies within the problem's own bounds; the objective moves by the
    same relative order. Set ``lp_bound_margin=0`` to pass the bounds unchanged.
    Labelled approximate for LPs: objectives agree with HiGHS to about 1e-8 relative
    only (measured up to 3e-8 on random 16-variable LPs), short of the 1e-8 the project
    asks of an exact backend; the ``simplex`` backend is the fast exact LP choice.
    QPs are exact.
    """

    name = "daqp"
    kinds = frozenset({"lp", "qp"})
    requires = ("daqp",)
    approximate = frozenset({"lp"})
    install = "pip install daqp"
    defaults: ClassVar[dict[str, Any]] = {"primal_tol": 1e-9, "iter_limit": 10000}

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _DaqpPrepared(self.name, problem, settings)


register(DaqpBackend())

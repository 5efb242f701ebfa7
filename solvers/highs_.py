"""HiGHS backend through ``highspy`` directly (LP by dual simplex, QP by active set).

The model is passed once (``Highs.passModel``, plus ``passHessian`` for a QP); each
solve changes only the costs and row/column bounds that were updated and calls
``Highs.run`` again, which restarts from the previous optimal basis.  Equality rows
are rows with equal lower and upper bounds, inequality rows have ``-inf`` as lower
bound.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np

from thrustalloc.errors import BackendError

from .base import Backend, Prepared
from .certified import polish_setting, polished
from .problems import LP, QP, FloatArray, SolverStatus, stack_rows
from .registry import register

__all__ = ["HighsBackend"]


@contextlib.contextmanager
def stdout_to_devnull() -> Iterator[None]:
    """Send what C code writes to file descriptor 1 to /dev/null meanwhile.

    ``highspy.Highs()`` prints a copyright banner from C++ before any option can be
    set; a library must not write to its caller's standard output.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
        yield
    finally:
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


class _HighsPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        import highspy

        super().__init__(backend, problem)
        n = problem.n
        A, m_eq, m_ub = stack_rows(problem)
        self._m_eq, self._m = m_eq, m_eq + m_ub
        with stdout_to_devnull():
            h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        settings = dict(settings)
        self._warm = bool(settings.pop("warm_start", True))
        self._polish = polish_setting(settings, problem)
        for k, v in settings.items():
            if h.setOptionValue(k, v) != highspy.HighsStatus.kOk:
                raise BackendError(f"{backend}: cannot set option {k!r} to {v!r}")
        # HiGHS compares time_limit with the run time summed over the instance's life;
        # each solve moves it to "this limit from now" so that it applies per call
        self._time_limit = float(settings.get("time_limit", np.inf))
        self._timed = np.isfinite(self._time_limit)
        self._inf = highspy.kHighsInf
        self._rl = np.empty(self._m)
        self._ru = np.empty(self._m)
        self._fill_rows()
        lp = highspy.HighsLp()
        lp.num_col_ = n
        lp.num_row_ = self._m
        lp.col_cost_ = self.cost
        lp.col_lower_ = self._clip(self.lb)
        lp.col_upper_ = self._clip(self.ub)
        lp.row_lower_ = self._rl
        lp.row_upper_ = self._ru
        mat = lp.a_matrix_
        mat.format_ = highspy.MatrixFormat.kColwise
        nz = A != 0
        mat.start_ = np.concatenate([[0], np.cumsum(nz.sum(axis=0))]).astype(np.int32)
        mat.index_ = np.nonzero(nz.T)[1].astype(np.int32)
        mat.value_ = A.T[nz.T]
        mat.num_col_ = n
        mat.num_row_ = self._m
        lp.a_matrix_ = mat
        if h.passModel(lp) == highspy.HighsStatus.kError:
            raise BackendError(f"{backend}: passModel failed")
        if isinstance(problem, QP):
            L = np.tril(problem.P)
            nzh = L != 0
            hess = highspy.HighsHessian()
            hess.dim_ = n
            hess.format_ = highspy.HessianFormat.kTriangular
            hess.start_ = np.concatenate([[0], np.cumsum(nzh.sum(axis=0))]).astype(np.int32)
            hess.index_ = np.nonzero(nzh.T)[1].astype(np.int32)
            hess.value_ = L.T[nzh.T]
            if h.passHessian(hess) == highspy.HighsStatus.kError:
                raise BackendError(f"{backend}: passHessian failed")
        self._h = h
        self._cols = np.arange(n, dtype=np.int32)
        self._rows = np.arange(self._m, dtype=np.int32)
        ms = highspy.HighsModelStatus
        self._optimal = ms.kOptimal
        self._status = {
            ms.kOptimal: SolverStatus.OPTIMAL,
            ms.kInfeasible: SolverStatus.INFEASIBLE,
            ms.kUnbounded: SolverStatus.UNBOUNDED,
        }
        self._ambiguous = ms.kUnboundedOrInfeasible
        self._bounded = bool(np.all(np.isfinite(self.lb)) and np.all(np.isfinite(self.ub)))
        self._error = highspy.HighsStatus.kError

    def _run(self, h: Any) -> None:
        if not self._warm:
            h.clearSolver()
        if self._timed:
            h.setOptionValue("time_limit", self._time_limit + h.getRunTime())
        if h.run() == self._error:
            raise BackendError(f"{self.backend}: Highs.run returned an error")

    def farkas(self) -> FloatArray | None:
        """HiGHS' dual ray after an infeasible LP solve (checked by the caller)."""
        try:
            _, has_ray, ray = self._h.getDualRay()
        except Exception:
            return None
        return np.array(ray, dtype=float) if has_ray and len(ray) == self._m else None

    def row_duals(self) -> FloatArray | None:
        """HiGHS' row duals after an optimal solve, equality rows first (None if none).

        A caller uses them as candidate directions it checks itself, never as a verdict.
        """
        try:
            sol = self._h.getSolution()
        except Exception:
            return None
        y = np.array(sol.row_dual, dtype=float)
        return y if sol.dual_valid and len(y) == self._m else None

    def reset(self) -> None:
        """Drop the basis of the previous solve (the next one starts cold)."""
        self._h.clearSolver()

    def _clip(self, v: FloatArray) -> FloatArray:
        return np.clip(v, -self._inf, self._inf)

    def _fill_rows(self) -> None:
        m_eq = self._m_eq
        if self.b_eq is not None:
            self._rl[:m_eq] = self.b_eq
            self._ru[:m_eq] = self.b_eq
        if self.b_ub is not None:
            self._rl[m_eq:] = -self._inf
            self._ru[m_eq:] = self.b_ub

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        h = self._h
        if changed & 1:
            h.changeColsCost(self.n, self._cols, self.cost)
        if changed & 6:
            self._fill_rows()
            h.changeRowsBounds(self._m, self._rows, self._rl, self._ru)
        if changed & 24:
            h.changeColsBounds(self.n, self._cols, self._clip(self.lb), self._clip(self.ub))
            self._bounded = bool(np.all(np.isfinite(self.lb)) and np.all(np.isfinite(self.ub)))
        self._run(h)
        ms = h.getModelStatus()
        if ms not in self._status and ms != self._ambiguous:
            # the QP solver can cycle when hot-started (seen with highspy 1.16 on
            # ill-conditioned Hessians): retry once from scratch
            h.clearSolver()
            self._run(h)
            ms = h.getModelStatus()
        raw = h.modelStatusToString(ms)
        status = self._status.get(ms)
        if status is None:
            # an LP whose variables are all bounded cannot be unbounded
            status = (
                SolverStatus.INFEASIBLE
                if ms == self._ambiguous and self._bounded
                else SolverStatus.FAILED
            )
        info = h.getInfo()
        iters = int(info.simplex_iteration_count) + max(int(info.qp_iteration_count), 0)
        if status is SolverStatus.FAILED and self._polish is not None:
            # a QP stopped early (iteration or time limit): its point may still polish
            sol = h.getSolution()
            x = np.array(sol.col_value) if sol.value_valid else None
            if x is not None and x.shape == (self.n,) and np.isfinite(x).all():
                x, status, raw = polished(self, self._polish, x, status, raw)
                return (x if status is SolverStatus.OPTIMAL else None), status, iters, raw
        if status is not SolverStatus.OPTIMAL:
            self.error_bound = np.nan
            return None, status, iters, raw
        x, status, raw = polished(
            self, self._polish, np.array(h.getSolution().col_value), status, raw
        )
        return x, status, iters, raw


class HighsBackend(Backend):
    """HiGHS via highspy: dual simplex for LPs, primal active set for QPs.

    Exact for LPs: dual simplex ends on a basis, so LP objectives match any other
    exact solver to round-off.  QPs: on ill-conditioned problems (``P = D'D + 1e-6 I``,
    ``D`` of rank 6) the QP solver stops with ``x`` up to ~0.14 away from the unique
    minimiser while the objective agrees (measured); its answer is the starting guess
    of the solver-neutral KKT polish (:mod:`thrustalloc.solvers.polish`), whose answer
    is returned only when its certificate bounds ``|x - x*|`` by 1e-7 (so QPs without
    inequality rows are exact); else HiGHS' own, with ``raw_status`` saying it is
    approximate (``kkt_polish=False`` always returns HiGHS' own).  Defaults
    tighten primal and dual feasibility tolerances to 1e-9 and switch presolve off
    so that statuses are definite (no ``Primal infeasible or unbounded``) and hot
    starts reuse the basis of the previous solve.  The QP solver of highspy 1.16 was
    seen to cycle forever on about 1 in 1000 hot-started ill-conditioned QPs, so
    ``qp_iteration_limit`` is capped and a solve that hits it is retried once cold.
    ``time_limit`` (s) and the iteration limits apply to each solve: HiGHS counts its
    time limit over the life of an instance, so the wrapper moves it forward by the
    run time so far before every solve. ``warm_start=False`` starts every solve from
    scratch: slower, but the answer then never depends on the previous solves.
    """

    name = "highs"
    kinds = frozenset({"lp", "qp"})
    requires = ("highspy",)
    approximate: frozenset[str] = frozenset()  # QPs: certified by the polish (see above)
    install = "pip install highspy"
    defaults: ClassVar[dict[str, Any]] = {
        "presolve": "off",
        "primal_feasibility_tolerance": 1e-9,
        "dual_feasibility_tolerance": 1e-9,
        "qp_iteration_limit": 5000,
        "time_limit": 10.0,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _HighsPrepared(self.name, problem, settings)


register(HighsBackend())

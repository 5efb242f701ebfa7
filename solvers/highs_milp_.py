r"""Mixed-integer linear programmes on HiGHS (``highspy``), prepared once, solved often.

A neutral problem in HiGHS' own row form (nothing here knows about thrusters):

.. math::

    \min_x\; c^T x \quad\text{s.t.}\quad r_{lo} \le A x \le r_{hi},\quad
    lb \le x \le ub,\quad x_j \in \mathbb{Z}\ (j \in J)

:class:`MILP` holds the data; :meth:`MILP.prepare` passes the model to one
``highspy.Highs`` instance once. Each :meth:`PreparedMILP.solve` changes only the row
and column bounds set since the previous solve (:meth:`PreparedMILP.set_rows`,
:meth:`PreparedMILP.set_cols`), hands HiGHS a start (a MIP start: HiGHS completes a
partial or infeasible one by fixing its integers and solving the LP that remains) and
runs it under a time limit of its own. With no integer column the problem is an LP:
the solve keeps its basis between calls and reports row duals and a Farkas ray.

HiGHS' copyright banner, written from C++ when an instance is made, is kept off the
caller's standard output (as in :mod:`thrustalloc.solvers.highs_`). ``highspy`` is
imported by :meth:`MILP.prepare`, never when this module is imported.

Examples
--------
>>> import numpy as np
>>> from thrustalloc.solvers.highs_milp_ import MILP
>>> # min x0 + x1  s.t.  x0 + x1 >= 1.5, x0 integer in [0, 3], x1 in [0, 0.7]
>>> p = MILP([1.0, 1.0], [[1.0, 1.0]], [1.5], [np.inf], [0, 0], [3, 0.7], [True, False])
>>> sol = p.prepare().solve()
>>> sol.status.value, float(sol.objective), float(sol.x[0])
('optimal', 1.5, 1.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from time import perf_counter
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import BackendError, BackendNotFound

from .base import module_available
from .highs_ import stdout_to_devnull
from .problems import SolverStatus

__all__ = ["MILP", "MilpSolution", "PreparedMILP"]

FloatArray = NDArray[np.float64]


def _vector(value: ArrayLike, n: int, name: str) -> FloatArray:
    arr = np.array(value, dtype=float)
    if arr.shape != (n,) or np.isnan(arr).any():
        raise ValueError(f"{name}: expected {n} numbers (no NaN), found shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False, init=False)
class MILP:
    """A mixed-integer LP ``min c x`` over rows ``row_lo <= A x <= row_hi`` and bounds.

    Parameters
    ----------
    c : array_like, shape (n,)
        Cost.
    A : array_like, shape (m, n)
        Row matrix (dense; stored column-wise in HiGHS).
    row_lo, row_hi : array_like, shape (m,)
        Row bounds (``-inf`` / ``inf`` for none; equal values make an equality).
    lb, ub : array_like, shape (n,)
        Column bounds.
    integer : array_like of bool, shape (n,)
        True for the integer columns.

    Raises
    ------
    ValueError
        Shapes that do not fit, NaN, or ``lb > ub``.
    """

    c: FloatArray
    A: FloatArray
    row_lo: FloatArray
    row_hi: FloatArray
    lb: FloatArray
    ub: FloatArray
    integer: NDArray[np.bool_]

    def __init__(
        self,
        c: ArrayLike,
        A: ArrayLike,
        row_lo: ArrayLike,
        row_hi: ArrayLike,
        lb: ArrayLike,
        ub: ArrayLike,
        integer: ArrayLike,
    ) -> None:
        cost = np.array(c, dtype=float)
        n = cost.shape[0] if cost.ndim == 1 else -1
        if n < 1 or not np.isfinite(cost).all():
            raise ValueError(f"c: expected a vector of finite numbers, found shape {cost.shape}")
        mat = np.array(A, dtype=float)
        if mat.ndim != 2 or mat.shape[1] != n or not np.isfinite(mat).all():
            raise ValueError(f"A: expected finite numbers of shape (m, {n}), found {mat.shape}")
        m = mat.shape[0]
        ints = np.array(integer, dtype=bool)
        if ints.shape != (n,):
            raise ValueError(f"integer: expected {n} booleans, found shape {ints.shape}")
        values = {
            "c": cost,
            "A": mat,
            "row_lo": _vector(row_lo, m, "row_lo"),
            "row_hi": _vector(row_hi, m, "row_hi"),
            "lb": _vector(lb, n, "lb"),
            "ub": _vector(ub, n, "ub"),
            "integer": ints,
        }
        if np.any(values["lb"] > values["ub"]) or np.any(values["row_lo"] > values["row_hi"]):
            raise ValueError("lb > ub (or row_lo > row_hi) for some column (row)")
        for k, v in values.items():
            v.setflags(write=False)
            object.__setattr__(self, k, v)

    @property
    def n(self) -> int:
        """Number of columns."""
        return int(self.c.shape[0])

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.A.shape[0])

    def prepare(self, **settings: Any) -> PreparedMILP:
        """Pass the model to HiGHS once (see :class:`PreparedMILP`).

        Parameters
        ----------
        **settings
            HiGHS options overriding :attr:`PreparedMILP.defaults`.

        Returns
        -------
        PreparedMILP

        Raises
        ------
        BackendNotFound
            highspy is not installed.
        BackendError
            HiGHS refused an option or the model.
        """
        return PreparedMILP(self, settings)


@dataclass(frozen=True, eq=False)
class MilpSolution:
    """The outcome of one :meth:`PreparedMILP.solve`.

    Attributes
    ----------
    x : ndarray or None
        The best point HiGHS holds (any status), or None when it has none.
    status : SolverStatus
        ``OPTIMAL`` (HiGHS closed the gap to its ``mip_rel_gap``), ``INFEASIBLE``
        (HiGHS' proof that no point exists), else ``FAILED`` (time limit and the rest;
        ``x`` may still hold an incumbent).
    objective : float
        ``c @ x`` as HiGHS reports it (``inf`` without ``x``).
    bound : float
        HiGHS' lower bound on the optimum (its dual bound; for an LP, the objective
        when optimal, ``-inf`` otherwise).
    nodes : int
        Branch-and-bound nodes (0 for an LP).
    raw_status : str
        HiGHS' own wording.
    solve_time : float
        Seconds in ``Highs.run``.
    row_duals : ndarray or None
        Row duals of an optimal LP (None for a MIP).
    """

    x: FloatArray | None
    status: SolverStatus
    objective: float
    bound: float
    nodes: int
    raw_status: str
    solve_time: float
    row_duals: FloatArray | None = None


class PreparedMILP:
    """A :class:`MILP` passed to one ``highspy.Highs`` instance, re-solved with new bounds.

    Parameters
    ----------
    problem : MILP
        The problem; its matrix and costs are fixed from now on.
    settings : dict
        HiGHS options overriding :attr:`defaults`.
    """

    #: HiGHS options set unless overridden: tight tolerances, the root-node extras that
    #: cost milliseconds on small models switched off. (Not ``threads``: HiGHS refuses a
    #: run whose count differs from that of its process-wide scheduler.)
    defaults: ClassVar[dict[str, Any]] = {
        "mip_rel_gap": 1e-9,
        "mip_abs_gap": 0.0,
        "mip_feasibility_tolerance": 1e-9,
        "primal_feasibility_tolerance": 1e-9,
        "dual_feasibility_tolerance": 1e-9,
        "mip_find_analytic_centre": False,
        "mip_detect_symmetry": False,
        "mip_heuristic_run_feasibility_jump": False,
        "mip_heuristic_run_rins": False,
        "mip_heuristic_run_rens": False,
        "mip_heuristic_run_root_reduced_cost": False,
        "mip_allow_restart": False,
    }

    def __init__(self, problem: MILP, settings: dict[str, Any]) -> None:
        if not module_available("highspy"):
            raise BackendNotFound("MILP needs highspy; install it with: pip install highspy")
        import highspy

        self.problem = problem
        n, m = problem.n, problem.m
        self.mip = bool(problem.integer.any())
        with stdout_to_devnull():
            h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        options = {**self.defaults, **settings}
        if not self.mip:
            options = {k: v for k, v in options.items() if not k.startswith("mip_")}
        for k, v in options.items():
            if h.setOptionValue(k, v) != highspy.HighsStatus.kOk:
                raise BackendError(f"highs MILP: cannot set option {k!r} to {v!r}")
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, m
        lp.col_cost_ = problem.c
        lp.col_lower_ = np.clip(problem.lb, -inf, inf)
        lp.col_upper_ = np.clip(problem.ub, -inf, inf)
        lp.row_lower_ = np.clip(problem.row_lo, -inf, inf)
        lp.row_upper_ = np.clip(problem.row_hi, -inf, inf)
        mat = lp.a_matrix_
        mat.format_ = highspy.MatrixFormat.kColwise
        A = problem.A
        nz = A != 0
        mat.start_ = np.concatenate([[0], np.cumsum(nz.sum(axis=0))]).astype(np.int32)
        mat.index_ = np.nonzero(nz.T)[1].astype(np.int32)
        mat.value_ = A.T[nz.T]
        mat.num_col_, mat.num_row_ = n, m
        lp.a_matrix_ = mat
        if self.mip:
            kind = highspy.HighsVarType
            lp.integrality_ = [kind.kInteger if j else kind.kContinuous for j in problem.integer]
        if h.passModel(lp) == highspy.HighsStatus.kError:
            raise BackendError("highs MILP: passModel failed")
        self._h = h
        self._inf = inf
        self._error = highspy.HighsStatus.kError
        ms = highspy.HighsModelStatus
        self._optimal, self._infeasible = ms.kOptimal, ms.kInfeasible
        self._start = highspy.HighsSolution()
        self._cols = np.arange(n, dtype=np.int32)

    def set_rows(self, index: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> None:
        """Change the bounds of rows ``index`` for the following solves."""
        idx = np.asarray(index, dtype=np.int32)
        lo_a = np.clip(np.asarray(lo, dtype=float), -self._inf, self._inf)
        hi_a = np.clip(np.asarray(hi, dtype=float), -self._inf, self._inf)
        if self._h.changeRowsBounds(len(idx), idx, lo_a, hi_a) == self._error:
            raise BackendError("highs MILP: changeRowsBounds failed")

    def set_cols(self, index: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> None:
        """Change the bounds of columns ``index`` for the following solves."""
        idx = np.asarray(index, dtype=np.int32)
        lo_a = np.clip(np.asarray(lo, dtype=float), -self._inf, self._inf)
        hi_a = np.clip(np.asarray(hi, dtype=float), -self._inf, self._inf)
        if self._h.changeColsBounds(len(idx), idx, lo_a, hi_a) == self._error:
            raise BackendError("highs MILP: changeColsBounds failed")

    def reset(self) -> None:
        """Forget the basis and the solution of the previous solve."""
        self._h.clearSolver()

    def solve(self, start: FloatArray | None = None, time_limit: float = np.inf) -> MilpSolution:
        """Solve with the bounds in force.

        Parameters
        ----------
        start : ndarray, shape (n,), optional
            A point for HiGHS to start from (a MIP start; ignored for an LP).
        time_limit : float
            Seconds this solve may take (HiGHS stops with its best point so far).

        Returns
        -------
        MilpSolution

        Raises
        ------
        BackendError
            ``Highs.run`` returned an error.
        """
        h = self._h
        if self.mip:
            h.clearSolver()  # the start given (or none) is the only history a solve has
            if start is not None:
                self._start.col_value = start
                self._start.value_valid = True
                h.setSolution(self._start)
        limit = float(time_limit)
        h.setOptionValue("time_limit", limit + h.getRunTime() if np.isfinite(limit) else np.inf)
        t0 = perf_counter()
        if h.run() == self._error:
            raise BackendError("highs MILP: Highs.run returned an error")
        elapsed = perf_counter() - t0
        ms = h.getModelStatus()
        info = h.getInfo()
        raw = h.modelStatusToString(ms)
        status = (
            SolverStatus.OPTIMAL
            if ms == self._optimal
            else SolverStatus.INFEASIBLE
            if ms == self._infeasible
            else SolverStatus.FAILED
        )
        has_x = int(info.primal_solution_status) == 2  # kSolutionStatusFeasible
        sol = h.getSolution() if has_x else None
        x = np.array(sol.col_value, dtype=float) if sol is not None else None
        objective = float(info.objective_function_value) if x is not None else np.inf
        if self.mip:
            bound, nodes, duals = float(info.mip_dual_bound), int(info.mip_node_count), None
        else:
            optimal = status is SolverStatus.OPTIMAL and sol is not None
            bound = objective if optimal else -np.inf
            nodes = 0
            duals = np.array(sol.row_dual, dtype=float) if optimal and sol.dual_valid else None
        return MilpSolution(x, status, objective, bound, max(nodes, 0), raw, elapsed, duals)

    def farkas(self) -> FloatArray | None:
        """After an infeasible LP solve, HiGHS' dual ray over the rows (the caller checks it)."""
        try:
            _, has_ray, ray = self._h.getDualRay()
        except Exception:
            return None
        return np.array(ray, dtype=float) if has_ray and len(ray) == self.problem.m else None

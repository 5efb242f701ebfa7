r"""Branch and bound for LPs with semi-continuous variables, on any prepared LP backend.

The problem (nothing here knows about thrusters):

.. math::

    \min_x\; c^T x \quad\text{s.t.}\quad A x = b,\quad lb \le x \le ub,\quad
    x_i = 0 \ \text{or}\ x_i \ge s_i,\quad \#\{i : x_i > 0\} \le K

The LP relaxation drops the semi-continuity (its hull is ``[0, ub_i]``) and the count.
A node whose LP optimum has some ``0 < x_i < s_i`` branches on the most violated
``i``: ``x_i = 0`` or ``x_i >= s_i``; one with too many nonzeros branches on a
nonzero variable not yet forced on. Nodes are taken best bound first (the LP
objectives are lower bounds), deeper first among equal bounds. A node LP is the
prepared problem re-solved with new bounds: on the compiled dual simplex
(:mod:`thrustalloc.solvers.dualsimplex_`) a bound change costs a few warm pivots.

The search stops when the best bound left is within ``rtol`` of the incumbent (then
``status`` is optimal and ``bound`` is that lower bound), when the tree is empty and no
point was found (infeasible), or at the node or time limit (failed; ``x`` holds the
incumbent, if any).

Examples
--------
>>> import numpy as np
>>> from thrustalloc.solvers import LP, get_backend
>>> from thrustalloc.solvers.branch import SemiContinuous
>>> # x0 + x1 = 0.3, each 0 or in [0.2, 1]: one of them carries it all
>>> lp = get_backend("highs").prepare(LP([1.0, 1.1], A_eq=[[1.0, 1.0]], b_eq=[0.3],
...                                      lb=[0, 0], ub=[1, 1]))
>>> r = SemiContinuous(lp).solve(np.array([0.3]), np.zeros(2), np.ones(2), np.full(2, 0.2))
>>> r.status.value, r.x.round(9).tolist()
('optimal', [0.3, 0.0])
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from time import perf_counter

import numpy as np
from numpy.typing import NDArray

from .base import Prepared
from .problems import SolverStatus

__all__ = ["BranchResult", "SemiContinuous"]

FloatArray = NDArray[np.float64]

#: A value within this of zero (or of its threshold) is taken as on it.
SNAP = 1e-9


@dataclass(frozen=True, eq=False)
class BranchResult:
    """What :meth:`SemiContinuous.solve` found.

    Attributes
    ----------
    x : ndarray or None
        The best point found (the incumbent).
    status : SolverStatus
        ``OPTIMAL`` (gap within ``rtol``), ``INFEASIBLE`` (no point), or ``FAILED``
        (node or time limit).
    objective : float
        ``c @ x`` (inf without ``x``).
    bound : float
        Lower bound on the optimum when the search stopped.
    nodes : int
        LPs solved.
    """

    x: FloatArray | None
    status: SolverStatus
    objective: float
    bound: float
    nodes: int


class SemiContinuous:
    """Branch and bound over one prepared LP ``min c x, A x = b, lb <= x <= ub``.

    Parameters
    ----------
    lp : Prepared
        The relaxation, prepared once on an exact LP backend; its bounds are changed
        per node (the first ``n`` variables are the semi-continuous ones).
    """

    def __init__(self, lp: Prepared) -> None:
        self.lp = lp

    def _node(
        self, b: FloatArray, lo: FloatArray, hi: FloatArray
    ) -> tuple[float, FloatArray] | None:
        sol = self.lp.solve(b_eq=b, lb=lo, ub=hi)
        if sol.status is not SolverStatus.OPTIMAL:
            return None
        return sol.objective, sol.x

    def solve(
        self,
        b: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        least: FloatArray,
        cap: int | None = None,
        *,
        rtol: float = 1e-9,
        max_nodes: int = 10_000,
        deadline: float = np.inf,
        guesses: tuple[NDArray[np.bool_], ...] = (),
    ) -> BranchResult:
        """Solve for the right-hand side ``b`` and these bounds.

        Parameters
        ----------
        b : ndarray
            Equality right-hand side.
        lb, ub : ndarray, shape (n,)
            Bounds (``lb_i > 0`` forces ``x_i`` on).
        least : ndarray, shape (n,)
            Smallest nonzero value ``s_i`` (``s_i <= lb_i`` where ``lb_i > 0``).
        cap : int, optional
            Most nonzero variables.
        rtol : float
            Relative gap at which the incumbent is accepted.
        max_nodes : int
            Most LPs to solve.
        deadline : float
            ``time.perf_counter()`` value to stop at.
        guesses : tuple of bool arrays
            On/off patterns to try first for an incumbent (e.g. the previous answer's).

        Returns
        -------
        BranchResult
        """
        best, best_x, nodes = np.inf, None, 0
        for on in guesses:  # incumbents from patterns: on within [least, ub], off at 0
            lo = np.where(on, np.maximum(lb, least), 0.0)
            hi = np.where(on, ub, 0.0)
            if np.all(lo <= hi) and not np.any(~on & (lb > 0)):
                got = self._node(b, lo, hi)
                nodes += 1
                if got is not None and got[0] < best and self._admissible(got[1], least, cap):
                    best, best_x = got
        heap: list[tuple[float, int, FloatArray, FloatArray]] = [(-np.inf, 0, lb, ub)]
        count = 0
        while heap:
            bound = heap[0][0]
            if bound >= best - rtol * abs(best):
                break
            if nodes >= max_nodes or perf_counter() > deadline:
                return BranchResult(best_x, SolverStatus.FAILED, best, bound, nodes)
            _, _, lo, hi = heapq.heappop(heap)
            got = self._node(b, lo, hi)
            nodes += 1
            if got is None or got[0] >= best - rtol * abs(best):
                continue
            obj, x = got
            i = self._branch(x, lo, least, cap)
            if i < 0:
                best, best_x = obj, x
                continue
            off_hi = hi.copy()
            off_hi[i] = 0.0
            on_lo = lo.copy()
            on_lo[i] = max(lo[i], least[i])
            count += 1
            heapq.heappush(heap, (obj, -count, on_lo, hi))
            if lb[i] <= 0:
                count += 1
                heapq.heappush(heap, (obj, -count, lo, off_hi))
        if best_x is None:
            return BranchResult(None, SolverStatus.INFEASIBLE, np.inf, np.inf, nodes)
        bound = min(best, heap[0][0]) if heap else best
        return BranchResult(best_x, SolverStatus.OPTIMAL, best, bound, nodes)

    @staticmethod
    def _admissible(x: FloatArray, least: FloatArray, cap: int | None) -> bool:
        on = x > SNAP
        if np.any(on & (x < least - SNAP)):
            return False
        return cap is None or int(np.count_nonzero(on)) <= cap

    @staticmethod
    def _branch(x: FloatArray, lo: FloatArray, least: FloatArray, cap: int | None) -> int:
        """The variable to branch on, or -1 when ``x`` keeps every rule."""
        n = least.shape[0]
        u = x[:n]
        short = (u > SNAP) & (u < least - SNAP)
        if short.any():
            score = np.where(short, np.minimum(u, least - u) / np.maximum(least, SNAP), -1.0)
            return int(np.argmax(score))
        if cap is not None:
            on = u > SNAP
            if np.count_nonzero(on) > cap:
                free = on & (lo <= 0)
                if free.any():  # the smallest nonzero that is not forced on
                    return int(np.argmin(np.where(free, u, np.inf)))
        return -1

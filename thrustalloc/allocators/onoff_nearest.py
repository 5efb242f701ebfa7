"""The nearest impulse of the ``onoff`` allocator: least error, then least fuel at it.

When no valve pattern delivers the demand, the allocator answers the pattern of least
weighted L1 impulse error and, among those within ``e* (1 + ERROR_RTOL) + ERROR_ATOL``
of it, the least fuel. Both are searched first by the compiled branch and bound
(:class:`~thrustalloc.solvers.branch.SemiContinuous` over the elastic LPs, whose error
columns are continuous), then, when it does not settle them within its node budget,
by HiGHS' MILPs (:mod:`thrustalloc.allocators.onoff_models`). :class:`NearestImpulse`
returns the duty cycles and the bounds proved; the allocator judges the answer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from time import perf_counter

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocators.lp import ERROR_ATOL, ERROR_RTOL
from thrustalloc.allocators.onoff_models import OnOffModels, gap, gap_text
from thrustalloc.solvers import SolverStatus
from thrustalloc.solvers.highs_milp_ import MilpSolution, PreparedMILP

__all__ = ["Nearest", "NearestImpulse"]

FloatArray = NDArray[np.float64]
_OPT = SolverStatus.OPTIMAL


@dataclass(frozen=True)
class Nearest:
    """What :meth:`NearestImpulse.solve` found.

    Attributes
    ----------
    x : ndarray or None
        ``[u, z]`` of the answer (duty cycles, valves), None when nothing was settled.
    error : float
        The least weighted L1 error ``e*`` (scaled rows).
    error_gap : float
        Its proved relative gap (floor: what a met demand may miss by).
    error_bound : float
        The proved lower bound on the least error.
    fuel_bound : float
        The proved lower bound on the fuel at that error.
    nodes : int
        Branch-and-bound nodes of both searches.
    by : str
        ``"simplex"`` (the compiled search) or ``"highs"``.
    why : str
        Why nothing is answered (``""`` when ``x`` is set).
    """

    x: FloatArray | None
    error: float
    error_gap: float
    error_bound: float
    fuel_bound: float
    nodes: int
    by: str
    why: str = ""


class NearestImpulse:
    """Both searches of the nearest impulse over the prepared problems of ``models``.

    Parameters
    ----------
    models : OnOffModels
        The allocator's problems (``near_bb``, ``fuel_bb``, ``nearest``, ``fuel``).
    M : ndarray, shape (6, n)
        The scaled demand rows (for the slacks of a start).
    mip_gap : float
        Largest relative gap of an answer.
    met_error : float
        What a met demand may miss by, as a weighted L1 error (the gap floor).
    max_nodes : int
        Node budget of each compiled search before HiGHS takes over.
    """

    def __init__(
        self, models: OnOffModels, M: FloatArray, mip_gap: float, met_error: float, max_nodes: int
    ) -> None:
        self.models, self.M, self.n = models, M, M.shape[1]
        self.mip_gap, self.met_error, self.max_nodes = mip_gap, met_error, max_nodes

    def solve(
        self,
        b: FloatArray,
        bounds: tuple[FloatArray, FloatArray, FloatArray],
        cap: int | None,
        start: FloatArray | None,
        deadline: float,
    ) -> Nearest:
        """Least error for the scaled demand ``b``, then least fuel at it.

        ``bounds`` are the duty bounds and least nonzero duty cycles of the valves,
        ``start`` the previous answer's ``[u, z]`` (or None).
        """
        got = self._branched(b, bounds, cap, start, deadline)
        if got is not None:
            return got
        return self._highs(b, start, deadline)

    def _branched(
        self,
        b: FloatArray,
        bounds: tuple[FloatArray, FloatArray, FloatArray],
        cap: int | None,
        start: FloatArray | None,
        deadline: float,
    ) -> Nearest | None:
        n, rtol = self.n, 0.5 * self.mip_gap
        guesses = () if start is None else (start[n:] > 0.5,)
        opts = {"rtol": rtol, "max_nodes": self.max_nodes, "deadline": deadline}
        near = self.models.near_bb.solve(b, *bounds, cap, guesses=guesses, **opts)
        if near.status is not _OPT or near.x is None:
            return None
        e_star = near.objective
        limit = np.array([e_star * (1 + ERROR_RTOL) + ERROR_ATOL])
        pattern = (near.x > 1e-9,)
        fuel = self.models.fuel_bb.solve(b, *bounds, cap, guesses=pattern, b_ub=limit, **opts)
        if fuel.status is not _OPT or fuel.x is None:
            return None
        u = fuel.x
        x = np.r_[u, (u > 1e-9).astype(float)]
        e_gap = gap(e_star, near.bound, self.met_error)
        nodes = near.nodes + fuel.nodes
        return Nearest(x, e_star, e_gap, near.bound, fuel.bound, nodes, "simplex")

    def _highs(self, b: FloatArray, start: FloatArray | None, deadline: float) -> Nearest:
        """HiGHS' least-error MILP, then its least fuel at that error."""
        n, m = self.n, self.models
        first = None
        if start is not None:  # the previous pattern, with the slacks it needs now
            r = self.M @ start[:n] - b
            first = np.r_[start, np.maximum(r, 0.0), np.maximum(-r, 0.0)]
        m.nearest.set_rows(np.arange(6), b, b)
        near = _solve(m.nearest, first, deadline)
        what = "least-error MILP"
        if near is None or near.x is None:
            why = f"{what}: {'time limit' if near is None else near.raw_status}"
            return Nearest(None, math.nan, math.inf, -math.inf, -math.inf, 0, "highs", why)
        e_star = near.objective
        e_gap = gap(e_star, near.bound, self.met_error)
        if e_gap > self.mip_gap:
            why = f"{what} ({near.raw_status}): {gap_text(e_gap)}"
            return Nearest(None, e_star, e_gap, near.bound, -math.inf, near.nodes, "highs", why)
        m.fuel.set_rows(np.arange(6), b, b)
        m.fuel.set_rows([m.err_row], [-np.inf], [e_star * (1 + ERROR_RTOL) + ERROR_ATOL])
        sol = _solve(m.fuel, near.x, deadline)
        nodes = near.nodes + (0 if sol is None else sol.nodes)
        if sol is None or sol.x is None:
            why = "least fuel at the least error: "
            why += "time limit" if sol is None else sol.raw_status
            return Nearest(None, e_star, e_gap, near.bound, -math.inf, nodes, "highs", why)
        x = sol.x[: 2 * n]
        return Nearest(x, e_star, e_gap, near.bound, sol.bound, nodes, "highs")


def _solve(p: PreparedMILP, start: FloatArray | None, deadline: float) -> MilpSolution | None:
    left = deadline - perf_counter()
    return None if left <= 0 else p.solve(start, left)

"""Fuel-minimum allocation by linear programming (Tang et al. 2008)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._solved import SolvedAllocator, _Stage, as_weights
from thrustalloc.allocators.base import Answer, register
from thrustalloc.config import ThrusterConfig
from thrustalloc.solvers import LP, Prepared, SolverStatus, get_backend

__all__ = ["LpAllocator"]

#: Slack on the minimum wrench error when fuel is then minimised at that error:
#: ``e <= e* (1 + ERROR_RTOL) + ERROR_ATOL * f_ref`` (solver tolerances are ~1e-9). The
#: relative part is kept at round-off: a larger one lets the fuel step swap wrench for
#: fuel on far demands (at ``e* = 1e8`` a relative 1e-9 is 0.1 N of slack).
ERROR_RTOL = 1e-12
ERROR_ATOL = 1e-9

#: Relative perturbation of the fuel weights that breaks ties between thruster sets of
#: equal fuel: ``w_i (1 + TIE_BREAK g_i)``, fixed pseudo-random ``g_i`` in [0.25, 1]. The
#: optimum is then one definite set for almost every demand, so an answer depends on
#: the demand alone, never on earlier calls; fuel stays within 1e-9 of the least.
TIE_BREAK = 1e-9


@register
class LpAllocator(SolvedAllocator):
    r"""Least fuel that delivers the demand, within the thrust limits.

    .. math::

        \min_F\; w^T F \quad\text{s.t.}\quad D F = C,\quad f_{min} \le F \le f_{max}

    Fuel is proportional to total thrust at equal specific impulse (``w = 1``).
    When ``C`` is outside what the thrusters can make, the allocator first finds the
    nearest attainable wrench, minimising the weighted L1 error
    :math:`e^* = \min \lVert W_v (D F - C) \rVert_1` with torque rows divided by
    ``length`` so N·m and N compare, then the least fuel with error at most
    :math:`e^* (1 + 10^{-12}) + 10^{-9} f_{ref}` (``f_ref = max f_max``); the status is
    ``saturated`` once the verdict confirms the demand is out of reach. A demand with a
    component beyond ``HUGE_FACTOR`` (10) times ``max_j sum_i |D_ji| f_max_i`` is
    answered for its direction scaled to that size: the nearest wrench to that scaled
    demand, which for a far demand is close to, but not always exactly, the nearest to
    the demand itself. The problems are solved in thrusts scaled by ``f_max`` and wrench
    rows divided by ``f_ref``, so solver tolerances are relative to the thrust level.

    The LP optimum is often not unique (many thruster sets cost the same fuel). Ties are
    broken by a relative perturbation of ``1e-9`` of the fuel weights
    (:data:`TIE_BREAK`) and HiGHS solves from scratch, so on one backend an answer
    depends on the demand alone, not on earlier calls. Across backends compare fuel,
    limits and residual, not the thrusts.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    weights : array_like, shape (n,), optional
        Fuel weight of each thruster (default 1).
    length : float, optional
        Characteristic length, m, dividing torque errors (default: the layout's RMS
        torque arm, :func:`~thrustalloc.diagnostics.characteristic_length`).
    backend : str, optional
        Solver backend (default ``"explicit"``: exact, precomputed optimal bases with
        HiGHS as fallback); see ``thrustalloc.available_backends()``.
    solver_settings : mapping, optional
        Passed to the chosen backend's ``prepare`` (not to the fallbacks).
    fallbacks : sequence of str, optional
        Backends tried in order when the chosen one gives no answer that passes the
        verdict (default :attr:`default_chain`: ``explicit``, ``highs``, ``daqp``,
        without the chosen one; ``()`` for none).
    """

    name = "lp"
    default_backend = "explicit"
    default_chain = ("explicit", "highs", "daqp")

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        weights: ArrayLike | None = None,
        length: float | None = None,
        backend: str | None = None,
        solver_settings: Mapping[str, Any] | None = None,
        fallbacks: Sequence[str] | None = None,
    ) -> None:
        super().__init__(config, backend, solver_settings, fallbacks, length)
        n = config.n
        w = as_weights(weights, n, "weights")
        self.weights = None if weights is None else tuple(w.tolist())
        # no small-integer relation between the g_i (a golden-ratio sequence has them)
        g = np.random.default_rng(20110101).uniform(0.25, 1.0, n)
        self._cost = w * self._f_scale / self._f_ref * (1 + TIE_BREAK * g)
        self._n = n
        self._build_chain()
        first = self._stages[0]
        self._vertex0 = first.vertex
        self._backend0 = first.backend

    def _kind(self) -> str:
        return "lp"

    def _build(self, backend: str, settings: Mapping[str, Any]) -> tuple[Prepared, ...]:
        n = self._n
        M, cost = self._M, self._cost
        lb_u, ub_u = self._bounds()
        zero6 = np.zeros(6)
        b = get_backend(backend)
        if backend == "highs" or (backend == "explicit" and settings.get("fallback") is None):
            # HiGHS answers from scratch each call: its warm start picks among equal
            # optima by the history of solves
            settings = {"warm_start": False, **settings}
        # phase 0: least fuel, exact wrench
        exact = b.prepare(LP(cost, A_eq=M, b_eq=zero6, lb=lb_u, ub=ub_u), **settings)
        # phase 1: least L1 error; variables [u, s+, s-] with M u - s+ + s- = Wv C / f_ref
        A_err = np.hstack([M, -np.eye(6), np.eye(6)])
        lb = np.concatenate([lb_u, np.zeros(12)])
        ub = np.concatenate([ub_u, np.full(12, np.inf)])
        err_cost = np.concatenate([np.zeros(n), np.ones(12)])
        nearest = b.prepare(LP(err_cost, A_eq=A_err, b_eq=zero6, lb=lb, ub=ub), **settings)
        # phase 2: least fuel with error <= e*
        fuel = b.prepare(
            LP(
                np.concatenate([cost, np.zeros(12)]),
                A_eq=A_err,
                b_eq=zero6,
                A_ub=err_cost[None, :],
                b_ub=[0.0],
                lb=lb,
                ub=ub,
            ),
            **settings,
        )
        return exact, nearest, fuel

    def _allocate(self, wrench: NDArray[np.float64]) -> Answer:
        # the control-loop case, inlined: the explicit tables of the first backend
        # answer and the verdict finds the demand met; anything else takes the chain
        vertex = self._vertex0
        if vertex is not None and self._size <= self._huge:
            try:
                x = vertex(self._row_scale * wrench)
                thrusts = None if x is None else x * self._f_scale
            except Exception:  # a backend's own error: the chain takes it
                return self._through_chain(wrench, False)
            if thrusts is not None:
                if self._verdict.met(thrusts, wrench):
                    return thrusts, Status.OPTIMAL, 0, "", self._backend0, ""
                return self._through_chain(wrench, False, (thrusts, True, 0, ""))
            try:  # not in the tables: the rest of the first backend's solve
                first = self._solve_stage(self._stages[0], wrench, False, tables=False)
            except Exception:
                return self._through_chain(wrench, False)
            return self._through_chain(wrench, False, first)
        return super()._allocate(wrench)

    def _solve_stage(
        self, stage: _Stage, wrench: NDArray[np.float64], huge: bool, tables: bool = True
    ) -> tuple[NDArray[np.float64] | None, bool, int, str]:
        exact, nearest, fuel = stage.problems
        b = self._row_scale * wrench
        iterations = 0
        if not huge:  # a huge demand is out of reach: straight to the nearest wrench
            if stage.fast:
                x = exact.solve_x(b_eq=b)
                if x is not None:
                    return x * self._f_scale, True, 0, ""
            elif tables and stage.vertex is not None:
                x = stage.vertex(b)
                if x is not None:
                    return x * self._f_scale, True, 0, ""
            sol = exact.solve(b_eq=b)
            if sol.status is SolverStatus.OPTIMAL:
                return sol.x * self._f_scale, True, sol.iterations, ""
            if sol.status is not SolverStatus.INFEASIBLE:
                return None, True, sol.iterations, sol.raw_status
            iterations = max(sol.iterations, 0)
        near = nearest.solve(b_eq=b)
        iterations += max(near.iterations, 0)
        e_star = near.objective
        if near.status is not SolverStatus.OPTIMAL or not np.isfinite(e_star):
            return None, False, iterations, f"nearest attainable wrench: {near.raw_status}"
        bound = e_star * (1 + ERROR_RTOL) + ERROR_ATOL
        sol = fuel.solve(b_eq=b, b_ub=np.array([bound]))
        iterations += max(sol.iterations, 0)
        if sol.status is not SolverStatus.OPTIMAL:  # fall back on the nearest-wrench answer
            sol = near
        return (
            sol.x[: self._n] * self._f_scale,
            False,
            iterations,
            f"weighted L1 wrench error {e_star * self._f_ref:.6g} N",
        )

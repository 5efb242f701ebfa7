"""Fuel-minimum allocation by linear programming (Tang et al. 2008)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._solved import (
    SolvedAllocator,
    as_weights,
    characteristic_length,
    wrench_weights,
)
from thrustalloc.allocators.base import register
from thrustalloc.config import ThrusterConfig
from thrustalloc.solvers import LP, SolverStatus

__all__ = ["LpAllocator"]

#: Relative slack on the minimum wrench error when fuel is minimised at that error.
ERROR_SLACK = 1e-9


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
    :math:`e^* (1 + 10^{-9})`; the status is ``saturated``.

    The LP optimum is often not unique (many thruster sets cost the same fuel):
    compare fuel, limits and residual across backends, not the thrusts.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    weights : array_like, shape (n,), optional
        Fuel weight of each thruster (default 1).
    length : float, optional
        Characteristic length, m, dividing torque errors (default: the layout's RMS
        torque arm, :func:`characteristic_length`).
    backend : str, optional
        Solver backend (default ``"highs"``); see ``thrustalloc.available_backends()``.
    solver_settings : mapping, optional
        Passed to the backend's ``prepare``.
    """

    name = "lp"
    default_backend = "highs"

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        weights: ArrayLike | None = None,
        length: float | None = None,
        backend: str | None = None,
        solver_settings: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(config, backend, solver_settings)
        n = config.n
        self.weights = None if weights is None else tuple(as_weights(weights, n, "weights"))
        self.length = length
        w = as_weights(weights, n, "weights")
        wv = wrench_weights(characteristic_length(config) if length is None else length)
        D = config.D
        zero6 = np.zeros(6)
        # phase 0: least fuel, exact wrench
        self._exact = self._prepare(LP(w, A_eq=D, b_eq=zero6, lb=config.f_min, ub=config.f_max))
        # phase 1: least weighted L1 error; variables [F, s+, s-], D F - s+ + s- = C
        A_err = np.hstack([D, -np.eye(6), np.eye(6)])
        lb = np.concatenate([config.f_min, np.zeros(12)])
        ub = np.concatenate([config.f_max, np.full(12, np.inf)])
        err_cost = np.concatenate([np.zeros(n), wv, wv])
        self._nearest = self._prepare(LP(err_cost, A_eq=A_err, b_eq=zero6, lb=lb, ub=ub))
        # phase 2: least fuel with error <= e*
        self._fuel_at_error = self._prepare(
            LP(
                np.concatenate([w, np.zeros(12)]),
                A_eq=A_err,
                b_eq=zero6,
                A_ub=err_cost[None, :],
                b_ub=[0.0],
                lb=lb,
                ub=ub,
            )
        )
        self._n = n

    def _allocate(
        self, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        sol = self._exact.solve(b_eq=wrench)
        if sol.status is SolverStatus.OPTIMAL:
            message = self._limit_message(sol.x)
            status = Status.OUT_OF_LIMITS if message else Status.OPTIMAL
            return sol.x, status, sol.iterations, message
        if sol.status is not SolverStatus.INFEASIBLE:
            return sol.x, Status.FAILED, sol.iterations, f"{sol.backend}: {sol.raw_status}"
        return self._saturated(wrench, sol.iterations)

    def _saturated(
        self, wrench: NDArray[np.float64], iterations: int
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        near = self._nearest.solve(b_eq=wrench)
        iterations += max(near.iterations, 0)
        if near.status is not SolverStatus.OPTIMAL:
            return (
                near.x[: self._n],
                Status.FAILED,
                iterations,
                (f"{near.backend}: nearest attainable wrench: {near.raw_status}"),
            )
        e_star = near.objective
        bound = e_star * (1 + ERROR_SLACK) + 1e-15
        sol = self._fuel_at_error.solve(b_eq=wrench, b_ub=np.array([bound]))
        iterations += max(sol.iterations, 0)
        if sol.status is not SolverStatus.OPTIMAL:  # fall back on the nearest-wrench answer
            sol = near
        thrusts = sol.x[: self._n]
        message = self._limit_message(thrusts)
        if message:
            return thrusts, Status.OUT_OF_LIMITS, iterations, message
        return (
            thrusts,
            Status.SATURATED,
            iterations,
            (f"demand outside the attainable set: weighted L1 wrench error {e_star:.6g} N"),
        )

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
    wrench_weights,
)
from thrustalloc.allocators.base import register
from thrustalloc.allocators.batch import (
    FAILED,
    OUT_OF_LIMITS,
    SATURATED,
    loop_batch,
    within_limits,
)
from thrustalloc.config import ThrusterConfig
from thrustalloc.solvers import LP, SolverStatus, elastic_chain

__all__ = ["LpAllocator"]

#: Slack on the minimum wrench error when fuel is then minimised at that error:
#: ``e <= e* (1 + ERROR_RTOL) + ERROR_ATOL * f_ref`` (solver tolerances are ~1e-9 too).
ERROR_RTOL = 1e-9
ERROR_ATOL = 1e-9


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
    :math:`e^* (1 + 10^{-9}) + 10^{-9} f_{ref}` (``f_ref = max f_max``); the status is
    ``saturated``. The problems are solved in thrusts scaled by ``f_max`` and wrench rows
    divided by ``f_ref``, so solver tolerances are relative to the thrust level.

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
        torque arm, :func:`~thrustalloc.diagnostics.characteristic_length`).
    backend : str, optional
        Solver backend (default ``"simplex"``: exact, a compiled dual simplex
        warm-started from the previous cycle's basis, which also runs the saturated
        case's two LPs in the same compiled call, with HiGHS as fallback); see
        ``thrustalloc.available_backends()``.
    solver_settings : mapping, optional
        Passed to the backend's ``prepare``.
    """

    name = "lp"
    default_backend = "simplex"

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
        w = as_weights(weights, n, "weights")
        self.weights = None if weights is None else tuple(w)
        self.length = length
        wv = wrench_weights(config, length)
        # Solved in scaled units: u = F / f_max in [f_min/f_max, 1], wrench rows weighted
        # by Wv and divided by f_ref, so every tolerance is relative to the thrust level.
        f_ref = float(config.f_max.max())
        self._f_max = np.array(config.f_max)
        self._row_scale = wv / f_ref
        M = self._row_scale[:, None] * config.D * self._f_max
        cost = w * self._f_max / f_ref
        lb_u, ub_u = config.f_min / self._f_max, np.ones(n)
        zero6 = np.zeros(6)
        # phase 0: least fuel, exact wrench
        self._exact = self._prepare(LP(cost, A_eq=M, b_eq=zero6, lb=lb_u, ub=ub_u))
        # phase 1: least L1 error; variables [u, s+, s-] with M u - s+ + s- = Wv C / f_ref
        A_err = np.hstack([M, -np.eye(6), np.eye(6)])
        lb = np.concatenate([lb_u, np.zeros(12)])
        ub = np.concatenate([ub_u, np.full(12, np.inf)])
        err_cost = np.concatenate([np.zeros(n), np.ones(12)])
        self._nearest = self._prepare(LP(err_cost, A_eq=A_err, b_eq=zero6, lb=lb, ub=ub))
        # phase 2: least fuel with error <= e*
        self._fuel_at_error = self._prepare(
            LP(
                np.concatenate([cost, np.zeros(12)]),
                A_eq=A_err,
                b_eq=zero6,
                A_ub=err_cost[None, :],
                b_ub=[0.0],
                lb=lb,
                ub=ub,
            )
        )
        self._n = n
        self._f_ref = f_ref
        # all three phases in one compiled call when the backend offers it (else None)
        self._chain = elastic_chain(
            self._exact,
            self._nearest,
            self._fuel_at_error,
            self._row_scale,
            self._f_max,
            ERROR_RTOL,
            ERROR_ATOL,
        )

    def _allocate(
        self, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        if self._chain is not None:
            thrusts, phase, code, iterations, e_star = self._chain.solve(wrench)
            if code == 0:
                message = self._limit_message(thrusts)
                if message:
                    return thrusts, Status.OUT_OF_LIMITS, iterations, message
                if phase == 0:
                    return thrusts, Status.OPTIMAL, iterations, ""
                return thrusts, Status.SATURATED, iterations, self._saturation_message(e_star)
            # not settled by the kernel: the phases one by one, with their fallbacks
        sol = self._exact.solve(b_eq=self._row_scale * wrench)
        if sol.status is SolverStatus.OPTIMAL:
            thrusts = sol.x * self._f_max
            message = self._limit_message(thrusts)
            status = Status.OUT_OF_LIMITS if message else Status.OPTIMAL
            return thrusts, status, sol.iterations, message
        if sol.status is not SolverStatus.INFEASIBLE:
            return (
                sol.x * self._f_max,
                Status.FAILED,
                sol.iterations,
                f"{sol.backend}: {sol.raw_status}",
            )
        return self._saturated(wrench, sol.iterations)

    def _saturated(
        self, wrench: NDArray[np.float64], iterations: int
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        b = self._row_scale * wrench
        near = self._nearest.solve(b_eq=b)
        iterations += max(near.iterations, 0)
        if near.status is not SolverStatus.OPTIMAL:
            return (
                near.x[: self._n] * self._f_max,
                Status.FAILED,
                iterations,
                (f"{near.backend}: nearest attainable wrench: {near.raw_status}"),
            )
        e_star = near.objective
        bound = e_star * (1 + ERROR_RTOL) + ERROR_ATOL
        sol = self._fuel_at_error.solve(b_eq=b, b_ub=np.array([bound]))
        iterations += max(sol.iterations, 0)
        if sol.status is not SolverStatus.OPTIMAL:  # fall back on the nearest-wrench answer
            sol = near
        thrusts = sol.x[: self._n] * self._f_max
        message = self._limit_message(thrusts)
        if message:
            return thrusts, Status.OUT_OF_LIMITS, iterations, message
        return thrusts, Status.SATURATED, iterations, self._saturation_message(e_star)

    def _saturation_message(self, e_star: float) -> str:
        return (
            "demand outside the attainable set: weighted L1 wrench error "
            f"{e_star * self._f_ref:.6g} N"
        )

    def _allocate_batch(
        self, wrenches: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.int64], dict[int, str]]:
        if self._chain is None:
            return loop_batch(self, wrenches)
        thrusts, phase, code, iters, errors = self._chain.solve_many(wrenches)
        codes = np.where(phase == 0, 0, SATURATED).astype(np.int8)
        messages: dict[int, str] = {}
        for i in np.flatnonzero(code != 0):  # not settled by the kernel: the slow path
            x, status, it, message = self._allocate(wrenches[i])[:4]
            thrusts[i] = x
            codes[i] = _CODES[status]
            iters[i] = it
            if message:
                messages[int(i)] = message
        settled = code == 0
        bad = settled & ~within_limits(self, thrusts)
        codes[bad] = OUT_OF_LIMITS
        for i in np.flatnonzero(settled & (codes == SATURATED)):
            messages[int(i)] = self._saturation_message(float(errors[i]))
        for i in np.flatnonzero(bad):
            messages[int(i)] = self._limit_message(thrusts[i])
        return thrusts, codes, iters, messages


_CODES = {Status.OPTIMAL: 0, Status.SATURATED: SATURATED, Status.OUT_OF_LIMITS: OUT_OF_LIMITS}
_CODES[Status.FAILED] = FAILED

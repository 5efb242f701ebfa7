"""Bounded least-squares allocation by quadratic programming."""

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
from thrustalloc.allocators.limits import rate_limit
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError
from thrustalloc.solvers import QP, SolverStatus

__all__ = ["QpAllocator"]


@register
class QpAllocator(SolvedAllocator):
    r"""Thrusts within limits whose wrench is nearest the demand, in least squares.

    .. math::

        \min_F\; \lVert W_v (D F - C) \rVert^2 / f_{ref}^2
                 + \varepsilon \lVert W_u (F - F_{pref}) / f_{max} \rVert^2
        \quad\text{s.t.}\quad f_{min} \le F \le f_{max}

    ``W_v = diag(1/L, 1/L, 1/L, 1, 1, 1)`` turns torque into force with the
    characteristic length ``L``; ``f_ref = max f_max``. The problem is solved in thrusts
    scaled by ``f_max`` (``u = F / f_max`` in ``[f_min/f_max, 1]``), so the cost matrix
    is of order one whatever the thrust level. The small regularisation makes the
    minimiser unique; it pulls the thrusts towards ``F_pref`` (default 0, so towards
    low fuel) at the price of a wrench error of order ``eps``.

    Status: ``optimal`` when the weighted wrench error is at most
    ``residual_tol * f_ref``, else ``saturated`` (the demand is out of reach and the
    answer is the least-squares nearest attainable wrench).

    The regularised problem is ill-conditioned (ten eigenvalues of order ``eps``):
    interior-point and ADMM solvers at their default tolerances can return thrusts far
    from the minimiser while their objective looks converged. The default backend is
    the dual active-set solver DAQP, which returns the unique minimiser.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    eps : float, default 1e-6
        Regularisation weight (> 0).
    thrust_weights : array_like, shape (n,), optional
        ``W_u`` diagonal (default 1).
    preferred : array_like, shape (n,), optional
        ``F_pref``, N (default 0).
    length : float, optional
        Characteristic length, m (default: the layout's RMS torque arm).
    residual_tol : float, default 1e-4
        Weighted wrench error, relative to ``f_ref``, above which the answer is
        ``saturated``.
    max_rate : float or array_like, shape (n,), optional
        Rate limit, N/s (``inf`` for none), with ``dt``: each thrust stays within
        ``max_rate * dt`` of the previous command, inside the current limits
        (see :mod:`thrustalloc.allocators.limits`).
    dt : float, optional
        Control period, s, of the rate limit (required with ``max_rate``).
    backend : str, optional
        Solver backend (default ``"daqp"``).
    solver_settings : mapping, optional
        Passed to the backend's ``prepare``.
    """

    name = "qp"
    default_backend = "daqp"

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        eps: float = 1e-6,
        thrust_weights: ArrayLike | None = None,
        preferred: ArrayLike | None = None,
        length: float | None = None,
        residual_tol: float = 1e-4,
        max_rate: ArrayLike | None = None,
        dt: float | None = None,
        backend: str | None = None,
        solver_settings: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(config, backend, solver_settings)
        self._rate, self.max_rate, self.dt = rate_limit(config, max_rate, dt, "qp")
        if not (np.isfinite(eps) and eps > 0):
            raise OptionError(f"qp: eps must be a positive number, found {eps!r}")
        if not (np.isfinite(residual_tol) and residual_tol > 0):
            raise OptionError(f"qp: residual_tol must be positive, found {residual_tol!r}")
        n = config.n
        self.eps = float(eps)
        wu = as_weights(thrust_weights, n, "thrust_weights")
        self.thrust_weights = None if thrust_weights is None else tuple(wu)
        self.preferred = None if preferred is None else tuple(np.asarray(preferred, float))
        self.length = length
        self.residual_tol = float(residual_tol)
        f_pref = np.zeros(n) if preferred is None else np.asarray(preferred, dtype=float)
        if f_pref.shape != (n,) or not np.all(np.isfinite(f_pref)):
            raise OptionError(f"qp: preferred must be {n} finite thrusts, found {preferred!r}")
        wu2 = wu**2
        wv = wrench_weights(config, length)
        self._f_max = np.array(config.f_max)
        f_ref = float(config.f_max.max())
        # scaled variables u = F / f_max; residual r = Wv (D_s u - C) / f_ref
        M = (wv[:, None] * (config.D * self._f_max)) / f_ref  # (6, n)
        P = 2.0 * (M.T @ M + self.eps * np.diag(wu2))
        P = 0.5 * (P + P.T)
        # q(C) = G @ C + q0
        self._G = -2.0 * (M.T * wv) / f_ref
        self._q0 = -2.0 * self.eps * wu2 * (f_pref / self._f_max)
        self._tol2 = self.residual_tol**2  # on the residual divided by f_ref
        self._M = M
        self._Wf = wv / f_ref
        self._f_ref = f_ref
        self._qp = self._prepare(QP(P, self._q0, lb=config.f_min / self._f_max, ub=np.ones(n)))

    def _allocate(
        self, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        sol = self._qp.solve(q=self._G @ wrench + self._q0)
        if sol.status is not SolverStatus.OPTIMAL:
            return (
                sol.x * self._f_max,
                Status.FAILED,
                sol.iterations,
                (f"{sol.backend}: {sol.raw_status}"),
            )
        thrusts = sol.x * self._f_max
        message = self._limit_message(thrusts)
        if message:
            return thrusts, Status.OUT_OF_LIMITS, sol.iterations, message
        r = self._M @ sol.x  # weighted, scaled wrench of the thrusts
        r -= self._Wf * wrench
        err2 = r @ r
        if err2 > self._tol2:
            err = float(np.sqrt(err2)) * self._f_ref
            return (
                thrusts,
                Status.SATURATED,
                sol.iterations,
                (f"demand outside the attainable set: weighted wrench error {err:.6g} N"),
            )
        return thrusts, Status.OPTIMAL, sol.iterations, ""

"""Bounded least-squares allocation by quadratic programming."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._qp_call import BoxCall
from thrustalloc.allocators._solved import SolvedAllocator, Stage, as_weights
from thrustalloc.allocators.base import Answer, register
from thrustalloc.allocators.batch import BatchRows
from thrustalloc.allocators.certificate import SATURATED_RTOL, qp_slack
from thrustalloc.allocators.limits import rate_limit
from thrustalloc.allocators.options import caller_stacklevel
from thrustalloc.allocators.products import rows_times
from thrustalloc.allocators.rows import scaled_rows, solve_cost_rows
from thrustalloc.allocators.saturation import check_policy, qp_problems, qp_saturated
from thrustalloc.allocators.verdict import CERT_RTOL, Verdict
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError
from thrustalloc.numeric import MAX_RATIO, number, real_array
from thrustalloc.solvers import QP, Prepared, SolverStatus, get_backend

__all__ = ["QpAllocator"]

_OPTIMAL = Status.OPTIMAL

#: Layouts of up to this many thrusters take the ``boxqp`` backend by default, larger
#: ones DAQP. Per call, boxqp is the faster on paper16 and on slowly moving demands up
#: to this size; on independent random demands DAQP is from about 16 thrusters of a
#: random layout on (benchmarks/bench_allocators.py, docs/guide/backends.md).
BOXQP_MAX_THRUSTERS = 24


@register
class QpAllocator(BoxCall, SolvedAllocator):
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
    ``residual_tol * f_ref``, else ``saturated`` once the verdict confirms the demand is
    out of reach (the answer is then the least-squares nearest attainable wrench). A
    demand with a component beyond ``HUGE_FACTOR`` (10) times
    ``max_j sum_i |D_ji| f_max_i`` is answered for its direction scaled to that size.

    The regularised problem is ill-conditioned (ten eigenvalues of order ``eps``):
    interior-point and ADMM solvers at their default tolerances can return thrusts far
    from the minimiser while their objective looks converged. The default backend,
    up to ``BOXQP_MAX_THRUSTERS`` (24) thrusters, is ``boxqp``: a compiled primal
    active-set method warm-started from the last call, whose answer passes the box
    QP's KKT conditions, checked in the same compiled call as the cost, the met test
    and a saturated answer's certificate; above, the dual active-set solver DAQP.
    Both return the unique minimiser.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    eps : float, default 1e-6
        Regularisation weight, in ``(0, 1e12]`` (``MAX_RATIO``).
    weights : array_like, shape (n,), optional
        ``W_u`` diagonal: each thruster's weight in the regularisation (default 1), in
        ``[1e-12, 1e12]``, with ``eps`` times the largest weight squared at most 1e12.
    preferred : array_like, shape (n,), optional
        ``F_pref``, N (default 0): a thrust in ``[0, f_max]`` for each thruster.
    length : float, optional
        Characteristic length, m (default: the layout's RMS torque arm).
    residual_tol : float, default 1e-4
        Weighted wrench error (at most 1e12), relative to ``f_ref``, above which the answer is not
        ``optimal``; it is ``saturated`` once the verdict confirms the demand is out of
        reach.
    saturation : {"nearest", "direction", "torque_first"}, default "nearest"
        What to answer for a demand out of reach: the least-squares nearest wrench (as
        above), the largest fraction of the demand along its own direction, or the
        least torque error first (see ``thrustalloc.allocators.saturation``).
    max_rate : float or array_like, shape (n,), optional
        Rate limit, N/s (``inf`` for none), with ``dt``: each thrust stays within
        ``max_rate * dt`` of the previous command, inside the current limits
        (see ``thrustalloc.allocators.limits``).
    dt : float, optional
        Control period, s, of the rate limit (required with ``max_rate``).
    backend : str, optional
        Solver backend (default ``"boxqp"`` up to 24 thrusters, else ``"daqp"``).
    solver_settings : mapping, optional
        Passed to the chosen backend's ``prepare`` (not to the fallbacks).
    fallbacks : sequence of str, optional
        Backends tried in order when the chosen one gives no answer that passes the
        verdict (default :attr:`default_chain`: ``boxqp``, ``daqp``,
        ``qpsolvers:quadprog``, ``highs``, without the chosen one; ``()`` for none).
    thrust_weights : array_like, shape (n,), optional
        Former name of ``weights`` (deprecated: taken with a ``DeprecationWarning``
        for one release; giving both is an error).

    Raises
    ------
    OptionError
        A bad option value, or both ``weights`` and ``thrust_weights``.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> qp = ta.allocator("qp", ta.load_config("paper16"), weights=[2.0] * 16)
    >>> qp.allocate([0, 0, 0, 0.01, 0.01, 0.02]).status
    <Status.OPTIMAL: 'optimal'>
    """

    name = "qp"
    default_backend = "boxqp"
    default_chain = ("boxqp", "daqp", "qpsolvers:quadprog", "highs")
    renamed_options = MappingProxyType({"thrust_weights": "weights"})
    _l2 = True
    # beyond 1e4 x HUGE_FACTOR x reach the L2 nearest wrench to a demand and to its
    # direction at that size differ in error by under (reach / size)^2 of it; nearer,
    # the demand is solved as it is
    _far_factor = 1e4

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        eps: float = 1e-6,
        weights: ArrayLike | None = None,
        preferred: ArrayLike | None = None,
        length: float | None = None,
        residual_tol: float = 1e-4,
        saturation: str = "nearest",
        max_rate: ArrayLike | None = None,
        dt: float | None = None,
        backend: str | None = None,
        solver_settings: Mapping[str, Any] | None = None,
        fallbacks: Sequence[str] | None = None,
        thrust_weights: ArrayLike | None = None,
    ) -> None:
        if thrust_weights is not None:
            if weights is not None:
                raise OptionError(
                    "qp: give weights, not both weights and thrust_weights (its former name)"
                )
            warnings.warn(
                "qp: thrust_weights is deprecated and goes in the next release; "
                "use weights (the same per-thruster weights)",
                DeprecationWarning,
                stacklevel=caller_stacklevel(),
            )
            weights = thrust_weights
        if backend is None:
            backend = self.default_backend if config.n <= BOXQP_MAX_THRUSTERS else "daqp"
        super().__init__(config, backend, solver_settings, fallbacks, length)
        self._rate, self.max_rate, self.dt = rate_limit(config, max_rate, dt, "qp")
        self.saturation = check_policy(saturation, "qp")
        if not 0 < number(eps, "qp: eps", OptionError) <= MAX_RATIO:
            raise OptionError(f"qp: eps must be a number in (0, 1e12], found {eps!r}")
        if not 0 < number(residual_tol, "qp: residual_tol", OptionError) <= MAX_RATIO:
            raise OptionError(f"qp: residual_tol must be in (0, 1e12], found {residual_tol!r}")
        n = config.n
        self.eps = float(eps)
        wu = as_weights(weights, n, "weights")
        self.weights = None if weights is None else tuple(wu.tolist())
        f_pref = (
            np.zeros(n)
            if preferred is None
            else real_array(preferred, "qp: preferred (N)", OptionError)
        )
        if f_pref.shape != (n,):
            raise OptionError(f"qp: preferred must be {n} finite thrusts, found {preferred!r}")
        for i in np.flatnonzero(~((f_pref >= 0) & (f_pref <= config.f_max))):
            raise OptionError(
                f"qp: preferred thrust of {config.names[i]} is {f_pref[i]:g} N; give a thrust "
                f"in [0, f_max = {config.f_max[i]:g}] N"
            )
        self.preferred = None if preferred is None else tuple(f_pref.tolist())
        self.residual_tol = float(residual_tol)
        wu2 = wu**2
        if not self.eps * float(wu2.max()) <= MAX_RATIO:
            raise OptionError(
                f"qp: eps x weight^2 = {self.eps * float(wu2.max()):g} is above 1e12 "
                "(MAX_RATIO): the regularisation would drown the wrench error; lower eps "
                "or the weights"
            )
        M = self._M  # (6, n): residual r = M u - Wv C / f_ref
        P = 2.0 * (M.T @ M + self.eps * np.diag(wu2))
        self._P = 0.5 * (P + P.T)
        # q(C) = G @ C + q0
        self._G = -2.0 * (M.T * self._wv) / self._f_ref
        self._q0 = -2.0 * self.eps * wu2 * (f_pref / self._f_scale)
        self._wu2 = wu2
        self._u_pref = f_pref / self._f_scale
        self._q_norm = -2.0 * wu2 * (f_pref / self._f_scale)  # least-norm step (policies)
        self._verdict = self._make_verdict()
        self._build_chain()
        self._first = self._stages[0]
        # the hot path's buffer (allocate() copies the answer) and compiled pieces
        self._OR = np.zeros(n + 4)  # the compiled call's answer | bound, gap, error, its
        self._out, self._R = self._OR[:n], self._OR[n:]
        from thrustalloc.allocators import _qp_kernel as kernel  # numba

        self._cost, self._met = kernel.linear_cost, kernel.scaled_met
        self._G = np.ascontiguousarray(self._G)
        self._met_C = self._verdict.packed(self._f_scale)
        self._met_for = self._verdict
        # with the boxqp kernel: cost, solve, met test and certificate in one call
        self._box = getattr(self._first.problems[0], "kernel_arrays", None)
        self._F, self._I = self._box or (None, None)
        self._backend0 = self._first.backend
        self._K = np.concatenate([self._G.ravel(), self._q0, np.zeros(11 * n + 12)])
        self._call, self._rows = kernel.qp_call, kernel.qp_rows
        self._pack()
        for w in (np.zeros(6), self._config.check_wrench(np.zeros(6))):  # compiles them now
            self._cost(self._G, self._q0, w, np.empty(n))
            self._met(np.zeros(n), w, self._met_C, self._out)
            if self._box is not None:
                self._call(self._K, self._F, self._I, w, self._OR)
        self._first.reset()  # nothing of those calls survives into the first one

    def _pack(self) -> None:
        """The compiled call's constants for the limits in force (into ``_K``)."""
        v = self._verdict
        self._met_C = v.packed(self._f_scale)
        more = [self._f_ref, self._error_slack(), SATURATED_RTOL, CERT_RTOL]
        at = self._G.size + self._config.n
        self._K[at:] = np.concatenate([self._met_C, v.f_min, v.f_max, more])
        self._met_for = v

    @property
    def thrust_weights(self) -> tuple[float, ...] | None:
        """Former name of ``weights`` (deprecated, goes in the next release)."""
        warnings.warn(
            "qp: thrust_weights is deprecated and goes in the next release; use weights",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.weights

    def _make_verdict(self) -> Verdict:
        if not hasattr(self, "residual_tol"):  # during the base class's set-up
            return super()._make_verdict()
        return Verdict(
            self._config,
            self._f_min_now,
            self._f_max_now,
            row_weights=self._wv,
            tol=self.residual_tol * self._f_ref,
            norm="2",
        )

    def _kind(self) -> str:
        return "qp"

    def _error_slack(self) -> float:
        if self.__dict__.get("_slack_for") is not self._verdict:  # once per set of limits
            slack = qp_slack(self.eps, self._wu2, *self._bounds(), self._u_pref)
            self._slack, self._slack_for = slack * self._f_ref**2, self._verdict
        return self._slack

    def _build(self, backend: str, settings: Mapping[str, Any]) -> tuple[Prepared, ...]:
        lb, ub = self._bounds()
        if backend == "daqp":
            # bounds held to 1e-11 of f_max: the minimiser is then the same to round-off
            # whatever the warm start (at 1e-9 it moves by ~2e-9 of f_max)
            settings = {"primal_tol": 1e-11, **settings}
        main = get_backend(backend).prepare(QP(self._P, self._q0, lb=lb, ub=ub), **settings)
        policy = qp_problems(
            self.saturation, backend, self._M, self._wu2, self.eps, lb, ub, settings
        )
        return (main, *policy)

    def _allocate(self, wrench: NDArray[np.float64]) -> Answer:
        # the control-loop case, inlined: the first backend's fast path answers and the
        # verdict finds the demand met; anything else takes the chain
        first = self._first
        if first.bounds != self._bounds_version:  # new limits: to the problems
            self._synced(first)
        if self._met_for is not self._verdict:  # the limits changed
            self._pack()
        if self._box is not None and self._size <= self._huge:
            return self._allocate_box(wrench)
        if first.fast and self._size <= self._huge:
            prepared = first.problems[0]
            q = prepared.cost  # written in place: solve_x then takes it without a copy
            self._cost(self._G, self._q0, wrench, q)
            try:
                x = prepared.solve_x(q=q)
            except Exception:  # a backend's own error: the chain takes it
                return self._through_chain(wrench, False)
            if x is not None:
                thrusts = self._out
                # Verdict.met, compiled, on the thrusts x * f_scale it writes to thrusts
                if self._met(x, wrench, self._met_C, thrusts):
                    its = getattr(prepared, "iterations", -1)
                    return thrusts, _OPTIMAL, its, "", first.backend, ""
                if self.saturation != "nearest":  # the policy answers, in _solve_stage
                    return self._through_chain(wrench, False)
                first_answer = (thrusts, False, getattr(prepared, "iterations", -1), "")
                return self._through_chain(wrench, False, first_answer)
        return super()._allocate(wrench)

    def _allocate_box(self, wrench: NDArray[np.float64]) -> Answer:
        """The control-loop case in one compiled call of the boxqp kernel (qp_call).

        The cost, the box QP (its answer proven by its KKT check), ``Verdict.met`` on
        the thrusts and, on a miss, the certificate ``certify`` gives a saturated
        answer (its residual direction separating the demand, then the gap);
        anything else goes through the chain. ``allocate()`` makes the call itself
        once armed (``BoxCall``).
        """
        self._arm()
        try:
            verdict, its = self._hot_call(wrench, self._out)
        except Exception:  # a backend's own error: the chain takes it
            return self._through_chain(wrench, False)
        return self._after_hot(wrench, verdict, its)

    def _solve_stage(
        self, stage: Stage, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64] | None, bool, int, str]:
        q = self._G @ wrench
        q += self._q0
        x = None
        if self._size > self._huge:  # rare: cold, so the answer does not depend on history
            stage.reset()
        if stage.fast:
            prepared = stage.problems[0]
            x = prepared.solve_x(q=q)
            iterations = getattr(prepared, "iterations", -1)
        if x is None:
            sol = stage.problems[0].solve(q=q)
            if sol.status is not SolverStatus.OPTIMAL:
                return None, False, sol.iterations, sol.raw_status
            x, iterations = sol.x, sol.iterations
        if self.saturation != "nearest":
            b = self._row_scale * wrench
            r = self._M @ x - b
            if r @ r > self.residual_tol**2:  # out of reach: the policy's answer
                u, its, note = qp_saturated(
                    self.saturation,
                    stage.problems[1:],
                    stage.backend,
                    self._M,
                    b,
                    self._q_norm,
                    self._q0,
                    self._bounds(),
                    (self._f_ref / self._wv[0], self._f_ref),
                )
                its += max(iterations, 0)
                if u is not None:
                    return u * self._f_scale, False, its, note
                return x * self._f_scale, False, its, f"{note}; nearest"
        return x * self._f_scale, False, iterations, ""

    def _allocate_batch(self, wrenches: NDArray[np.float64]) -> BatchRows:
        if self.saturation != "nearest":
            return super()._allocate_batch(wrenches)  # the policies: phase by phase
        k, n = wrenches.shape[0], self._config.n
        T = scaled_rows(wrenches, self._huge)
        thrusts = np.empty((k, n))
        settled = np.zeros(k, dtype=bool)
        iters = np.full(k, -1, dtype=np.int64)
        stage = self._stages[0]
        with self._lock:
            if stage.bounds != self._bounds_version:  # new limits: to the problems
                self._synced(stage)
            if self._box is not None:  # one compiled loop: each row's cost and box QP
                status = np.empty(k, dtype=np.int64)
                self._rows(self._K, *self._box, T, thrusts, status, iters)
                settled = status == 0
            else:  # one solver call per row
                Q = rows_times(T, self._G) + self._q0  # each row's cost
                solve_cost_rows(stage, Q, thrusts, settled, iters)
                thrusts *= self._f_scale
        return self._solved_rows(wrenches, (thrusts, np.zeros(k, dtype=bool), settled, iters))

"""Fuel-minimum allocation by linear programming (Tang et al. 2008)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._lp_call import ON_THE_BOUNDARY, ChainCall
from thrustalloc.allocators._lp_call import TIGHT_RESIDUAL as TIGHT_RESIDUAL  # lp's own constant
from thrustalloc.allocators._solved import SolvedAllocator, Stage, as_weights
from thrustalloc.allocators.base import Answer, register
from thrustalloc.allocators.batch import BatchRows
from thrustalloc.allocators.limits import rate_limit
from thrustalloc.allocators.rows import checked_rows, huge_rows, scaled_rows
from thrustalloc.allocators.saturation import check_policy, lp_problems, lp_saturated
from thrustalloc.config import ThrusterConfig
from thrustalloc.solvers import LP, Prepared, SolverStatus, get_backend
from thrustalloc.solvers.dualsimplex_ import elastic_chain

__all__ = ["LpAllocator"]

_OPTIMAL = Status.OPTIMAL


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


def _last_duals(chain: Any) -> Any:
    """``duals(demand)`` of a compiled chain: its nearest LP's duals at the last solve."""
    return lambda _demand: chain.nearest_duals()


@register
class LpAllocator(ChainCall, SolvedAllocator):
    r"""Least fuel that delivers the demand, within the thrust limits.

    .. math::

        \min_F\; w^T F \quad\text{s.t.}\quad D F = C,\quad f_{min} \le F \le f_{max}

    Fuel is proportional to total thrust at equal specific impulse (``w = 1``).
    When ``C`` is outside what the thrusters can make, the allocator first finds the
    nearest attainable wrench, minimising the weighted L1 error
    :math:`e^* = \min \lVert W_v (D F - C) \rVert_1` with torque rows divided by
    ``length`` so N·m and N compare, then the least fuel with error at most
    :math:`e^* (1 + 10^{-12}) + 10^{-9} f_{ref}` (``f_ref = max f_max``); the status is
    ``saturated`` once the verdict confirms the demand is out of reach and the answer
    carries its certificate: ``error_bound``, a lower bound on :math:`e^*` proved from
    the nearest-wrench LP's duals, and ``error_gap``, the answer's error above it, at
    most ``SATURATED_RTOL`` (1e-8) of the error plus ``f_ref`` (else the next backend
    answers; see ``thrustalloc.allocators.certificate``). A demand with a component
    beyond ``HUGE_FACTOR`` (10) times ``max_j sum_i |D_ji| f_max_i`` is solved for its
    direction scaled to that size and held to the certificate for the demand itself;
    when that answer is not the nearest, the demand is solved as it is. The problems
    are solved in thrusts scaled by ``f_max`` and wrench rows divided by ``f_ref``, so
    solver tolerances are relative to the thrust level.

    The LP optimum is often not unique (many thruster sets cost the same fuel). Ties are
    broken by a relative perturbation of ``1e-9`` of the fuel weights
    (``TIE_BREAK``) and HiGHS solves from scratch, so on one backend an answer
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
        torque arm, ``characteristic_length``).
    saturation : {"nearest", "direction", "torque_first"}, default "nearest"
        What to answer for a demand out of reach: the nearest attainable wrench (as
        above), the largest fraction of the demand along its own direction, or the
        least torque error first (see ``thrustalloc.allocators.saturation``).
    max_rate : float or array_like, shape (n,), optional
        Rate limit, N/s (``inf`` for none), with ``dt``: each thrust stays within
        ``max_rate * dt`` of the previous command, inside the current limits
        (see ``thrustalloc.allocators.limits``).
    dt : float, optional
        Control period, s, of the rate limit (required with ``max_rate``).
    backend : str, optional
        Solver backend (default ``"simplex"``: exact, a compiled dual simplex
        warm-started from the previous call's basis, which also runs the saturated
        case's two LPs in the same compiled call; HiGHS takes what it cannot settle);
        see ``thrustalloc.available_backends()``.
    solver_settings : mapping, optional
        Passed to the chosen backend's ``prepare`` (not to the fallbacks).
    fallbacks : sequence of str, optional
        Backends tried in order when the chosen one gives no answer that passes the
        verdict (default :attr:`default_chain`: ``simplex``, ``highs``, ``daqp``,
        without the chosen one; ``()`` for none).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> lp = ta.allocator("lp", ta.load_config("paper16"))
    >>> result = lp.allocate([0, 0, 0, 0.01, 0, 0])  # 0.01 N along x: least fuel
    >>> result.status.value, result.fuel, result.active
    ('optimal', 0.01, (0, 1))
    """

    name = "lp"
    default_backend = "simplex"
    default_chain = ("simplex", "highs", "daqp")

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        weights: ArrayLike | None = None,
        length: float | None = None,
        saturation: str = "nearest",
        max_rate: ArrayLike | None = None,
        dt: float | None = None,
        backend: str | None = None,
        solver_settings: Mapping[str, Any] | None = None,
        fallbacks: Sequence[str] | None = None,
    ) -> None:
        super().__init__(config, backend, solver_settings, fallbacks, length)
        self._rate, self.max_rate, self.dt = rate_limit(config, max_rate, dt, "lp")
        self.saturation = check_policy(saturation, "lp")
        n = config.n
        w = as_weights(weights, n, "weights")
        self.weights = None if weights is None else tuple(w.tolist())
        # no small-integer relation between the g_i (a golden-ratio sequence has them)
        g = np.random.default_rng(20110101).uniform(0.25, 1.0, n)
        self._cost = w * self._f_scale / self._f_ref * (1 + TIE_BREAK * g)
        self._n = n
        self._elastic: dict[str, Any] = {}  # backend -> its one-call form of the phases
        self._build_chain()
        first = self._stages[0]
        self._backend0 = first.backend
        # the simplex's one-call chain, with the verdict's "met" test compiled beside it
        self._chain0 = None if self._verdict.l2 else self._elastic.get(first.backend)
        self._checked: Any = None
        self._out = np.empty(n)  # the compiled call's answer (copied by allocate())
        if self._chain0 is not None:
            self._install_check()
            for w in (np.zeros(6), self._config.check_wrench(np.zeros(6))):
                self._chain0.call(w, self._out)  # compiles or loads it now, as allocate() does
            self._hot_call = self._chain0.hot_call()
            self._bounds_call = self._chain0.bounds_call()
            self._hot_out, self._hot_backend = self._out, self._backend0
            self._arm()
        for stage in self._stages:  # the nearest-wrench LP's duals, for the certificate
            chain = self._elastic.get(stage.backend)
            stage.duals = self._highs_duals if chain is None else _last_duals(chain)

    def _kind(self) -> str:
        return "lp"

    def _build(self, backend: str, settings: Mapping[str, Any]) -> tuple[Prepared, ...]:
        n = self._n
        M, cost = self._M, self._cost
        lb_u, ub_u = self._bounds()
        zero6 = np.zeros(6)
        b = get_backend(backend)
        if backend == "highs":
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
        # all three phases in one compiled call when the backend offers it
        chain = elastic_chain(
            exact, nearest, fuel, self._row_scale, self._f_scale, ERROR_RTOL, ERROR_ATOL
        )
        if chain is not None:
            self._elastic[backend] = chain
        policy = lp_problems(self.saturation, backend, M, cost, lb_u, ub_u, settings)
        return (exact, nearest, fuel, *policy)

    def _allocate(self, wrench: NDArray[np.float64]) -> Answer:
        chain = self._chain0
        if self._stages[0].bounds != self._bounds_version:  # new limits: to the problems
            self._synced(self._stages[0])
        if chain is not None and self._size <= self._huge:
            # the control-loop case in one compiled call: all phases and the verdict's
            # tests (Verdict.met with the same bounds and tolerance on a phase-0 answer;
            # on a saturated one, limits, not met, Verdict.separates on the
            # nearest-wrench LP's duals and the certificate of the nearest answer);
            # anything else goes through the chain
            if self._checked is not self._verdict:  # the limits changed
                self._install_check()
            self._arm()
            try:
                verdict, its = chain.call(wrench, self._out)
            except Exception:  # a backend's own error: the chain takes it
                return self._through_chain(wrench, False)
            return self._after_hot(wrench, verdict, its)
        return super()._allocate(wrench)

    def _solve_stage(
        self, stage: Stage, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64] | None, bool, int, str]:
        huge = self._size > self._huge  # the wrench is a huge demand scaled down
        chain = self._elastic.get(stage.backend)
        out_of_reach, iterations = False, 0
        if chain is not None:
            if huge:  # rare: from the crash bases, so the answer does not depend on history
                stage.reset()
            thrusts, phase, code, its, e_star = chain.solve(wrench)
            if code == 0:
                if phase == 0:
                    return thrusts, True, its, ""
                if self._verdict.met(thrusts, wrench):  # the least error is round-off
                    return None, False, its, ON_THE_BOUNDARY
                if self.saturation == "nearest":
                    return thrusts, False, its, self._error_note(e_star)
                out_of_reach, iterations = True, its  # the policy's answer below
            # not settled by the kernel: the phases one by one, with their fallbacks
        exact, nearest, fuel = stage.problems[:3]
        b = self._row_scale * wrench
        if not (huge or out_of_reach):  # out of reach: straight to the saturated answer
            if stage.fast:
                x = exact.solve_x(b_eq=b)
                if x is not None:
                    return x * self._f_scale, True, 0, ""
            sol = exact.solve(b_eq=b)
            if sol.status is SolverStatus.OPTIMAL:
                return sol.x * self._f_scale, True, sol.iterations, ""
            if sol.status is not SolverStatus.INFEASIBLE:
                return None, True, sol.iterations, sol.raw_status
            iterations = max(sol.iterations, 0)
        prefix = ""
        if self.saturation != "nearest":
            u, its, note = lp_saturated(
                self.saturation,
                stage.problems[3:],
                exact,
                stage.backend,
                self._M,
                b,
                self._bounds(),
                (self._f_ref / self._wv[0], self._f_ref),
            )
            iterations += its
            if u is not None:
                return u[: self._n] * self._f_scale, False, iterations, note
            prefix = f"{note}; nearest instead: "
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
            prefix + self._error_note(e_star),
        )

    def _highs_duals(self, demand: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """The duals of the nearest-wrench LP for ``demand``, solved on HiGHS if in the chain.

        For the certificate of an answer from a backend without duals of its own (in
        wrench units; the certificate checks whatever they prove).
        """
        stage = next((s for s in self._stages if s.backend == "highs"), None)
        if stage is None or not np.all(np.abs(demand) <= self._huge * 1e8):
            return ()
        nearest = self._synced(stage).problems[1]
        sol = nearest.solve(b_eq=self._row_scale * demand)
        duals = getattr(nearest, "row_duals", None)  # HiGHS has them
        y = duals() if duals is not None and sol.status is SolverStatus.OPTIMAL else None
        return () if y is None else (y[:6] * self._row_scale,)

    def _error_note(self, e_star: float) -> str:
        return f"weighted L1 wrench error {e_star * self._f_ref:.6g} N"

    def _allocate_batch(self, wrenches: NDArray[np.float64]) -> BatchRows:
        stage = self._stages[0]
        chain = self._chain0
        if self.saturation != "nearest" or chain is None:
            # the policies are solved phase by phase; a backend without the compiled
            # chain answers row by row
            return super()._allocate_batch(wrenches)
        big = huge_rows(wrenches, self._huge)
        T = scaled_rows(wrenches, self._huge) if big.any() else wrenches
        # a huge demand starts from the crash bases, as in allocate(): the rows are run
        # in segments that each begin at one
        huge = set(np.flatnonzero(big).tolist())
        cuts = [0, *sorted(i for i in huge if i > 0), len(T)]
        if stage.bounds != self._bounds_version:  # new limits: to the problems
            self._synced(stage)
        if self._checked is not self._verdict:  # and to the compiled tests
            self._install_check()
        parts = []
        for a, b in pairwise(cuts):
            if a in huge:
                stage.reset()
            parts.append(chain.call_many(T[a:b]))  # allocate()'s compiled call, row by row
        first = parts[0] if len(parts) == 1 else [np.concatenate(p) for p in zip(*parts)]
        return checked_rows(wrenches, first, big, self._error_note, self._answer_rows)

r"""On-times of on/off thrusters by mixed-integer programming (least fuel, minimum on-time).

A valve is open or shut; open, thruster ``i`` pushes its rated thrust ``f_max_i`` (the
layout's). In each control period ``P`` the allocator picks each on-time
:math:`t_i \in \{0\} \cup [t_{min,i}, P]` so that the impulse :math:`D\,(f_{max} \circ
t)` is the demanded :math:`C P`, with the least fuel :math:`\sum_i w_i f_{max,i} t_i`.
In duty cycles :math:`u_i = t_i / P` and binaries :math:`z_i` (valve fires or not):

.. math::

    \min_{u, z}\; \sum_i w_i f_{max,i} u_i \quad\text{s.t.}\quad D (f_{max} \circ u) = C,
    \quad \mu_i z_i \le u_i \le z_i,\quad \ell_i \le u_i \le h_i,\quad
    \textstyle\sum_i z_i \le K,\quad z \in \{0, 1\}^n

with :math:`\mu_i = t_{min,i} / P` and the limits in force as duty bounds
:math:`\ell_i = f_{min,i} / f_{max,i}`, :math:`h_i = f_{max,i}^{now} / f_{max,i}`
(``set_limits`` narrows the period-average thrust). Out of reach, the nearest
impulse: least weighted L1 error (torque rows divided by ``length``, as ``lp``), then
least fuel at that error; both are MILPs of the same rows with elastic columns. The
problems are built once (:mod:`thrustalloc.solvers.highs_milp_`); a call changes the
six demand rows, and the bounds when the limits changed.

Before any MILP, the continuous relaxation (the ``lp`` allocator's LP) is solved; when
its optimum already keeps every on-time rule, it is the MILP's optimum too, proved by
a Lagrangian bound computed here from its duals (any multipliers give a valid bound).
"""

from __future__ import annotations

import math
import threading
from time import perf_counter
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._solved import as_weights, wrench_weights
from thrustalloc.allocators.base import Allocator, Answer, register
from thrustalloc.allocators.batch import check_wrenches
from thrustalloc.allocators.lp import ERROR_ATOL, ERROR_RTOL
from thrustalloc.allocators.ontimes import (
    MODES,
    OnOffAllocation,
    OnOffBatch,
    check_min_on_time,
    ontime_violations,
)
from thrustalloc.allocators.verdict import Check, ReachResult
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.solvers import LP, SolverStatus, get_backend
from thrustalloc.solvers.branch import SemiContinuous
from thrustalloc.solvers.highs_milp_ import MILP, MilpSolution, PreparedMILP

__all__ = ["OnOffAllocator"]

FloatArray = NDArray[np.float64]

#: A duty cycle within this of a bound is put on it (HiGHS' tolerances are 1e-9).
SNAP = 1e-8
#: Most LPs of the branch and bound on the compiled simplex before HiGHS' MILP takes over.
BRANCH_NODES = 3000
#: Gaps are relative to ``max(objective, GAP_FLOOR)`` (scaled fuel: 1 is a full period
#: of the strongest thruster).
GAP_FLOOR = 1e-12
_OPT, _INF = SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE


def _gap(value: float, bound: float, floor: float) -> float:
    """Relative gap ``(value - bound) / max(|value|, floor)``, 0 when the bound meets it."""
    if not math.isfinite(value) or math.isnan(bound):
        return math.inf
    return max(0.0, value - bound) / max(abs(value), floor)


@register
class OnOffAllocator(Allocator):
    r"""On-times of on/off valves: least fuel with a minimum on-time, by MILP on HiGHS.

    Thrust while a valve is open is the thruster's rated ``f_max`` (the layout's). The
    answer is an :class:`~thrustalloc.allocators.ontimes.OnOffAllocation`: ``thrusts``
    are period-average thrusts ``f_max * on_times / period``, ``on_times`` the valve
    times (s) and ``gap`` the proved relative optimality gap. See the module notes for
    the formulation.

    Statuses: ``optimal`` when the demand is met (the verdict: finite, within the
    limits, wrench to its tolerance), every on-time keeps its rule, and the fuel is
    proved within ``mip_gap`` of the least (``gap <= mip_gap``). ``saturated`` when the
    answer keeps the limits and rules, its error and then its fuel are proved within
    ``mip_gap`` of the least, and the demand is certified out of reach: for the
    continuous relaxation as ``lp`` certifies (a checked separating direction or
    Farkas ray), or by the MILP's dual bound on the least error exceeding twice what a
    met demand may miss by. ``failed`` otherwise (time limit, solver error), with the
    ``f_min`` command. A thruster whose limits hold it on below its minimum on-time
    (stuck, ``f_min = f_max = F``) fires what they say, ``F / f_max * period``; one
    whose ``f_max`` limit is below its minimum on-time's thrust cannot fire. Thrusters
    held on by their limits count towards ``max_firing``; when they alone exceed it,
    the cap of that call is their number. Equal-fuel answers may differ with the warm
    start (the previous answer).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    period : float, default 0.1
        Control period, s.
    min_on_time : float or array_like, shape (n,), default 0.02
        Shortest time a valve may be open, s, in ``[0, period]``.
    mode : {"pulse", "bang"}, default "pulse"
        ``"pulse"``: on-times in ``{0} U [min_on_time, period]``; ``"bang"``: each valve
        open the whole period or shut (``min_on_time`` is then the period).
    max_firing : int, optional
        Most thrusters firing in one period (default: no cap).
    weights : array_like, shape (n,), optional
        Fuel weight of each thruster (default 1), as ``lp``'s.
    length : float, optional
        Characteristic length, m, dividing torque errors (default: the layout's RMS
        torque arm).
    mip_gap : float, default 1e-9
        Largest relative optimality gap of an ``optimal`` (or ``saturated``) answer.
    time_limit : float, optional
        Seconds one call may spend in HiGHS (default: half the period).
    warm_start : bool, default True
        Start each MILP from the previous answer's valve pattern.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> alloc = ta.allocator("onoff", ta.load_config("paper16"), period=0.1, min_on_time=0.02)
    >>> a = alloc.allocate([0, 0, 0, 0.002, 0, 0])  # 5 ms at 0.04 N: below 20 ms
    >>> a.status.value, sorted(a.on_times[a.on_times > 0].round(6).tolist())
    ('optimal', [0.02, 0.025])
    """

    name = "onoff"
    claims_limits = True

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        period: float = 0.1,
        min_on_time: float | ArrayLike = 0.02,
        mode: str = "pulse",
        max_firing: int | None = None,
        weights: ArrayLike | None = None,
        length: float | None = None,
        mip_gap: float = 1e-9,
        time_limit: float | None = None,
        warm_start: bool = True,
    ) -> None:
        super().__init__(config)
        n = config.n
        self.period = _positive(period, "period")
        tmin, self.min_on_time = check_min_on_time(config, min_on_time, self.period, "onoff")
        if mode not in MODES:
            raise OptionError(f"onoff: unknown mode {mode!r}; valid: {', '.join(MODES)}")
        self.mode = mode
        self._tmin = np.full(n, self.period) if mode == "bang" else tmin
        if max_firing is not None and (
            isinstance(max_firing, bool) or not isinstance(max_firing, (int, np.integer))
            or not 1 <= max_firing <= n
        ):
            raise OptionError(f"onoff: max_firing must be an integer in [1, {n}], found {max_firing!r}")
        self.max_firing = None if max_firing is None else int(max_firing)
        w = as_weights(weights, n, "onoff: weights")
        self.weights = None if weights is None else tuple(w.tolist())
        self.length = length
        gap = float(mip_gap) if isinstance(mip_gap, (int, float)) else math.nan
        if not 0 <= gap < 1:
            raise OptionError(f"onoff: mip_gap must be a number in [0, 1), found {mip_gap!r}")
        self.mip_gap = gap
        self.time_limit = None if time_limit is None else _positive(time_limit, "time_limit")
        self._limit = self.period / 2 if time_limit is None else self.time_limit
        if not isinstance(warm_start, bool):
            raise OptionError(f"onoff: warm_start must be True or False, found {warm_start!r}")
        self.warm_start = warm_start
        fr = np.array(config.f_max)
        f_ref = float(fr.max())
        self._fr, self._rs = fr, wrench_weights(config, length) / f_ref
        self._M = self._rs[:, None] * config.D * fr
        self._cost = w * fr / f_ref
        # a met demand misses by at most tol per row: this much weighted scaled L1 error
        self._met_error = self._verdict.tol * float(self._rs.sum())
        self._calls = threading.Lock()  # allocate() and its answer's on-times together
        self._last: tuple[FloatArray, float] | None = None
        self._start: FloatArray | None = None  # [u, z] of the previous answer
        self._build()

    # ------------------------------------------------------------------ set-up
    def _build(self) -> None:
        n, M = self._config.n, self._M
        mu = self._tmin / self.period
        I = np.eye(n)
        link = np.vstack([np.hstack([I, -I]), np.hstack([I, -np.diag(mu)])])
        rows = [np.hstack([M, np.zeros((6, n))]), link]
        lo = [np.zeros(6), np.full(n, -np.inf), np.zeros(n)]
        hi = [np.zeros(6), np.zeros(n), np.full(n, np.inf)]
        if self.max_firing is not None:
            rows.append(np.concatenate([np.zeros(n), np.ones(n)])[None, :])
            lo.append([-np.inf])
            hi.append([float(self.max_firing)])
        A = np.vstack(rows)
        ints = np.r_[np.zeros(n, bool), np.ones(n, bool)]
        opts = {"mip_rel_gap": 0.5 * self.mip_gap}
        ones, c = np.ones(2 * n), np.r_[self._cost, np.zeros(n)]
        lb, ub = np.zeros(2 * n), ones
        self._exact = MILP(c, A, np.concatenate(lo), np.concatenate(hi), lb, ub, ints).prepare(**opts)
        # elastic columns s+, s- on the demand rows: M u - s+ + s- = b
        E = np.zeros((A.shape[0], 12))
        E[:6, :6], E[:6, 6:] = -np.eye(6), np.eye(6)
        Ae = np.hstack([A, E])
        err = np.r_[np.zeros(2 * n), np.ones(12)]
        lbe, ube = np.r_[lb, np.zeros(12)], np.r_[ub, np.full(12, np.inf)]
        inte = np.r_[ints, np.zeros(12, bool)]
        rl, rh = np.concatenate(lo), np.concatenate(hi)
        self._nearest = MILP(err, Ae, rl, rh, lbe, ube, inte).prepare(**opts)
        fuel = np.r_[c, np.zeros(12)]
        Ac = np.vstack([Ae, err[None, :]])
        self._fuel = MILP(fuel, Ac, np.r_[rl, -np.inf], np.r_[rh, 0.0], lbe, ube, inte).prepare(**opts)
        self._err_row = Ac.shape[0] - 1
        self._relax = MILP(self._cost, M, np.zeros(6), np.zeros(6), np.zeros(n), np.ones(n), np.zeros(n, bool)).prepare()
        self._mips = (self._exact, self._nearest, self._fuel)
        self._synced = -1
        self._infeasible = False
        lp = LP(self._cost, A_eq=M, b_eq=np.zeros(6), lb=np.zeros(n), ub=np.ones(n))
        self._bb = SemiContinuous(get_backend("simplex").prepare(lp))

    def _limits_changed(self) -> None:
        self._version = self.__dict__.get("_version", -1) + 1

    def _sync(self) -> None:
        """Hand the limits in force to the prepared problems (once per change)."""
        n, P = self._config.n, self.period
        lo_u, hi_u = self._f_min_now / self._fr, self._f_max_now / self._fr
        lo_t, hi_t = lo_u * P, hi_u * P
        # held on below the minimum on-time: fires what the limits say
        self._free = (lo_t > 0) & (hi_t < self._tmin)
        self._least = np.where(self._free, lo_t, np.maximum(lo_t, self._tmin))
        self._lo_u, self._hi_u, self._lo_t, self._hi_t = lo_u, hi_u, lo_t, hi_t
        cols, link = np.arange(n), np.arange(6 + n, 6 + 2 * n)
        link_lo = np.where(self._free, -np.inf, 0.0)
        forced = int(np.count_nonzero(lo_u > 0))
        self._cap = None if self.max_firing is None else max(self.max_firing, forced)
        for p in self._mips:
            p.set_cols(cols, lo_u, hi_u)
            p.set_rows(link, link_lo, np.full(n, np.inf))
            if self._cap is not None:
                p.set_rows([6 + 2 * n], [-np.inf], [float(self._cap)])
        self._relax.set_cols(cols, lo_u, hi_u)
        self._synced = self._version

    # ------------------------------------------------------------------ hot path
    def allocate(self, wrench: ArrayLike) -> OnOffAllocation:
        """Allocate one wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N): on-times for one period.

        Returns
        -------
        OnOffAllocation
            With ``on_times`` (s) and ``gap``.

        Raises
        ------
        DemandError
            (a ``ValueError``) at once for anything but six real finite numbers.
        """
        with self._calls:
            self._last = None
            a = super().allocate(wrench)
            last = self._last
        times, gap = last if last is not None else (a.thrusts / self._fr * self.period, math.nan)
        return OnOffAllocation(
            a.thrusts, a.requested, a.status, a.allocator, a.config, a.options, a.backend,
            a.solve_time, a.iterations, a.message, a.fallback_reason, on_times=times, gap=gap,
        )

    def allocate_batch(self, wrenches: ArrayLike) -> OnOffBatch:
        """Allocate each row of an array (k, 6) in turn: an :class:`OnOffBatch`.

        Raises
        ------
        DemandError
            For anything but a (k, 6) array of real finite numbers.
        """
        t0 = perf_counter()
        W = check_wrenches(wrenches)
        rows = [self.allocate(w) for w in W]
        return OnOffBatch.from_rows(rows, W, self, perf_counter() - t0)

    @property
    def backend(self) -> str:
        """``"highs"``: the MILPs and the relaxation are solved by HiGHS."""
        return "highs"

    def _allocate(self, wrench: FloatArray) -> Answer:
        deadline = perf_counter() + self._limit
        if self._synced != self._version:
            self._sync()
        huge = self._size > self._huge
        target = wrench * (self._huge / self._size) if huge else wrench
        b = self._rs * target
        try:
            got = None if huge else self._branched(target, b, deadline)
            if got is None and not huge and not self._infeasible:
                got = self._exact_mip(target, b, deadline)
            if got is None:
                got = self._elastic(target, b, deadline, huge)
        except ThrustAllocError as exc:
            for p in (*self._mips, self._relax):
                p.reset()
            got = self._failed(f"HiGHS: {exc}", 0)
        return got

    def _answer(self, u: FloatArray, on: NDArray[np.bool_]) -> tuple[FloatArray | None, str]:
        """On-times (s) of duty cycles ``u`` with valves ``on``, or None and why not."""
        P = self.period
        bad_off = ~on & (u > SNAP)
        bad_on = on & ((u * P < self._least - SNAP * P) | (u * P > self._hi_t + SNAP * P))
        if bad_off.any() or bad_on.any():
            return None, "the solver's duty cycles break the on-time rows"
        t = np.where(on, np.clip(u * P, self._least, self._hi_t), 0.0)
        why = ontime_violations(t, self._least, self._hi_t, self._config.names)
        if not why and self._cap is not None and np.count_nonzero(t) > self._cap:
            why = f"{np.count_nonzero(t)} thrusters fire, more than max_firing = {self._cap}"
        return (None, why) if why else (t, "")

    def _done(
        self, t: FloatArray, status: Status, gap: float, its: int, message: str, by: str = "highs"
    ) -> Answer:
        u = t / self.period
        self._start = np.r_[u, (t > 0).astype(float)]
        self._last = (t, gap)
        return self._fr * u, status, its, message, by, ""

    def _failed(self, why: str, its: int) -> Answer:
        thrusts = np.array(self._f_min_now)
        self._last = (thrusts / self._fr * self.period, math.nan)
        return thrusts, Status.FAILED, its, f"{why}; the command is f_min", "", why

    def _branched(self, target: FloatArray, b: FloatArray, deadline: float) -> Answer | None:
        """Branch and bound on the compiled simplex; None when it settles nothing."""
        n = self._config.n
        guesses = () if self._start is None or not self.warm_start else (self._start[n:] > 0.5,)
        r = self._bb.solve(
            b, self._lo_u, self._hi_u, self._least / self.period, self._cap,
            rtol=0.5 * self.mip_gap, max_nodes=BRANCH_NODES, deadline=deadline, guesses=guesses,
        )
        self._infeasible = r.status is _INF
        if r.status is not _OPT or r.x is None:
            return None
        u = np.where(r.x > SNAP, r.x, 0.0)
        t, _ = self._answer(u, u > 0)
        if t is None or not self._verdict.met(self._fr * (t / self.period), target):
            return None
        gap = _gap(float(self._cost @ (t / self.period)), r.bound, GAP_FLOOR)
        if gap > self.mip_gap:
            return None
        return self._done(t, Status.OPTIMAL, gap, r.nodes, "", "simplex")

    def _solve(self, p: PreparedMILP, start: FloatArray | None, deadline: float) -> MilpSolution | None:
        left = deadline - perf_counter()
        return None if left <= 0 else p.solve(start if self.warm_start else None, left)

    def _pattern(self, x: FloatArray) -> tuple[FloatArray | None, str]:
        n = self._config.n
        u = np.where(x[:n] > SNAP, x[:n], 0.0)
        return self._answer(u, x[n : 2 * n] > 0.5)

    def _exact_mip(self, target: FloatArray, b: FloatArray, deadline: float) -> Answer | None:
        p = self._exact
        p.set_rows(np.arange(6), b, b)
        sol = self._solve(p, self._start, deadline)
        if sol is None:
            return self._failed("time limit reached before the MILP", 0)
        if sol.status is _INF or sol.x is None:
            return None  # no pattern found: the elastic problems say how far
        t, why = self._pattern(sol.x)
        if t is None:
            return self._failed(f"least-fuel MILP: {why}", sol.nodes)
        gap = _gap(float(self._cost @ (t / self.period)), sol.bound, GAP_FLOOR)
        if not self._verdict.met(self._fr * (t / self.period), target):
            return self._failed(f"least-fuel MILP ({sol.raw_status}): its answer misses the demand", sol.nodes)
        if gap > self.mip_gap:
            return self._failed(f"least-fuel MILP ({sol.raw_status}): gap {gap:.3g} above mip_gap {self.mip_gap:g}", sol.nodes)
        return self._done(t, Status.OPTIMAL, gap, sol.nodes, "")

    def _elastic(self, target: FloatArray, b: FloatArray, deadline: float, huge: bool) -> Answer:
        """Least error, then least fuel at that error; certified before ``saturated``."""
        n = self._config.n
        start = None
        if self._start is not None:  # the previous pattern, with the slacks it needs now
            r = self._M @ self._start[:n] - b
            start = np.r_[self._start, np.maximum(r, 0.0), np.maximum(-r, 0.0)]
        self._nearest.set_rows(np.arange(6), b, b)
        near = self._solve(self._nearest, start, deadline)
        if near is None or near.x is None:
            return self._failed(f"least-error MILP: {'time limit' if near is None else near.raw_status}", 0)
        e_star = near.objective
        gap_e = _gap(e_star, near.bound, self._met_error)
        if gap_e > self.mip_gap:
            return self._failed(f"least-error MILP ({near.raw_status}): gap {gap_e:.3g}", near.nodes)
        self._fuel.set_rows(np.arange(6), b, b)
        self._fuel.set_rows([self._err_row], [-np.inf], [e_star * (1 + ERROR_RTOL) + ERROR_ATOL])
        sol = self._solve(self._fuel, near.x, deadline)
        its = near.nodes + (0 if sol is None else sol.nodes)
        if sol is None or sol.x is None:
            return self._failed(f"least fuel at the least error: {'time limit' if sol is None else sol.raw_status}", its)
        t, why = self._pattern(sol.x)
        if t is None:
            return self._failed(f"least fuel at the least error: {why}", its)
        gap = max(gap_e, _gap(float(self._cost @ (t / self.period)), sol.bound, GAP_FLOOR))
        if gap > self.mip_gap:
            return self._failed(f"least fuel at the least error ({sol.raw_status}): gap {gap:.3g}", its)
        thrusts = self._fr * (t / self.period)
        check, detail = self._verdict.judge(thrusts, target, self._reach)
        if check is Check.MET:
            return self._done(t, Status.OPTIMAL, gap, its, "")
        if check is Check.MISSED and near.bound > 2 * self._met_error:
            check, detail = Check.OUT_OF_REACH, (
                f"no valve pattern meets it: the MILP's bound on the least weighted error is "
                f"{near.bound * self._fr.max():.6g} N"
            )
        if check is not Check.OUT_OF_REACH:
            return self._failed(f"answer not certified: {detail}", its)
        what = "far " if huge else ""
        note = f"weighted L1 impulse error {e_star * self._fr.max():.6g} N per period; {detail}"
        return self._done(t, Status.SATURATED, gap, its, f"demand {what}outside what the valves deliver: {note}")

    def _reach(self, wrench: FloatArray) -> ReachResult:
        """Out of reach of the continuous relaxation, by HiGHS' Farkas ray (checked)."""
        p = self._relax
        b = self._rs * wrench
        p.set_rows(np.arange(6), b, b)
        if p.solve().status is not _INF:
            return None
        ray = p.farkas()
        if ray is None:
            return None
        y = self._rs * ray
        if self._verdict.separates(y, wrench) or self._verdict.separates(-y, wrench):
            return False, None, "Farkas certificate from HiGHS, checked"
        return None


def _positive(value: Any, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"onoff: {what} must be a positive number of seconds, found {value!r}") from None
    if not (math.isfinite(v) and v > 0) or isinstance(value, bool):
        raise OptionError(f"onoff: {what} must be a positive number of seconds, found {value!r}")
    return v

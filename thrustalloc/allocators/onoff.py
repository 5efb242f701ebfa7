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

First a compiled branch and bound over the continuous relaxation
(``thrustalloc.solvers.branch``: warm dual simplex per node, minimum-impulse rows,
the previous answer's pattern as first incumbent), and over its elastic forms for the
nearest impulse (:mod:`thrustalloc.allocators.onoff_nearest`); past its node budget
HiGHS' MILPs answer (started from the best pattern known).
"""

from __future__ import annotations

import math
import threading
from time import perf_counter

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._solved import as_weights, wrench_weights
from thrustalloc.allocators.base import Allocator, Answer, register
from thrustalloc.allocators.batch import check_wrenches
from thrustalloc.allocators.onoff_models import OnOffModels, check_choices, gap_text, seconds
from thrustalloc.allocators.onoff_models import gap as gap_of
from thrustalloc.allocators.onoff_nearest import NearestImpulse
from thrustalloc.allocators.ontimes import (
    OnOffAllocation,
    OnOffBatch,
    check_min_on_time,
    ontime_violations,
)
from thrustalloc.allocators.rows import huge_scaled
from thrustalloc.allocators.verdict import Check, ReachResult
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ThrustAllocError
from thrustalloc.solvers import SolverStatus
from thrustalloc.solvers.highs_milp_ import MilpSolution, PreparedMILP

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


@register
class OnOffAllocator(Allocator):
    r"""On-times of on/off valves: least fuel with a minimum on-time, by branch and bound.

    Thrust while a valve is open is the thruster's rated ``f_max`` (the layout's). The
    answer is an ``OnOffAllocation``: ``thrusts``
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
    start.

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
        Seconds one call may spend solving (the branch and bound reads the clock every
        64 nodes, HiGHS gets what is left); past it the answer is ``failed`` unless
        already proved. Default: none, so that answers depend on the demand alone and
        never on the machine's load; a control loop sets one (e.g. half the period).
    warm_start : bool, default True
        Start each MILP from the previous answer's valve pattern.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> alloc = ta.allocator("onoff", ta.load_config("paper16"), period=0.1, min_on_time=0.02)
    >>> a = alloc.allocate([0, 0, 0, 0.002, 0, 0])  # 5 ms at 0.04 N: below 20 ms
    >>> on = a.on_times[a.on_times > 0]
    >>> a.status.value, bool(on.min() >= 0.02), bool(abs(a.residual).max() < 1e-12)
    ('optimal', True, True)
    """

    name = "onoff"
    claims_limits = True
    _cycle_state = ("_start",)  # the warm start picks among equal-fuel answers: copies keep it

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
        self.period = seconds(period, "period")
        tmin, self.min_on_time = check_min_on_time(config, min_on_time, self.period, "onoff")
        self.mode, self.max_firing, self.mip_gap, self.warm_start = check_choices(
            n, mode, max_firing, mip_gap, warm_start
        )
        self._tmin = np.full(n, self.period) if mode == "bang" else tmin
        w = as_weights(weights, n, "onoff: weights")
        self.weights = None if weights is None else tuple(w.tolist())
        self.length = length
        self.time_limit = None if time_limit is None else seconds(time_limit, "time_limit")
        self._limit = math.inf if time_limit is None else self.time_limit
        fr = np.array(config.f_max)
        f_ref = float(fr.max())
        self._fr, self._rs = fr, wrench_weights(config, length) / f_ref
        self._M = self._rs[:, None] * config.D * fr
        self._cost = w * fr / f_ref
        # a met demand misses by at most tol per row: this much weighted scaled L1 error
        self._met_error = self._verdict.tol * float(self._rs.sum())
        self._calls = threading.RLock()  # allocate() and its on-times; a batch holds it
        self._last: tuple[FloatArray, float] | None = None
        self._start: FloatArray | None = None  # [u, z] of the previous answer
        self._models = OnOffModels.build(
            self._M, self._cost, self._tmin / self.period, self.max_firing, self.mip_gap
        )
        self._exact = self._models.exact
        self._relax = self._models.relax
        self._near = NearestImpulse(
            self._models, self._M, self.mip_gap, self._met_error, BRANCH_NODES
        )
        self._synced, self._infeasible = -1, False

    def _limits_changed(self) -> None:
        self._version = self.__dict__.get("_version", -1) + 1

    def _sync(self) -> None:
        """Hand the limits in force to the prepared problems (once per change)."""
        P = self.period
        lo_u, hi_u = self._f_min_now / self._fr, self._f_max_now / self._fr
        lo_t, hi_t = lo_u * P, hi_u * P
        free = (lo_t > 0) & (hi_t < self._tmin)  # held on below the minimum on-time
        self._least = np.where(free, lo_t, np.maximum(lo_t, self._tmin))
        self._lo_u, self._hi_u, self._hi_t = lo_u, hi_u, hi_t
        self._least_u = self._least / P
        # an on-time within SNAP of the period of its bounds is put on them
        self._lo_snap, self._hi_snap = self._least - SNAP * P, hi_t + SNAP * P
        forced = int(np.count_nonzero(lo_u > 0))
        self._cap = None if self.max_firing is None else max(self.max_firing, forced)
        self._models.set_limits(lo_u, hi_u, np.where(free, -np.inf, 0.0), self._cap)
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
        return OnOffAllocation.of(a, times, gap)

    def allocate_batch(self, wrenches: ArrayLike) -> OnOffBatch:
        """Allocate each row of an array (k, 6) in turn: an ``OnOffBatch``.

        Raises
        ------
        DemandError
            For anything but a (k, 6) array of real finite numbers.
        """
        t0 = perf_counter()
        W = check_wrenches(wrenches)
        with self._calls, self._lock:  # one whole set of limits for every row
            rows = [self.allocate(w) for w in W]
            return OnOffBatch.from_rows(rows, W, self, perf_counter() - t0)

    @property
    def backend(self) -> str:
        """``"highs"`` (each answer names its own: ``simplex`` for the branch and bound)."""
        return "highs"

    def _allocate(self, wrench: FloatArray) -> Answer:
        deadline = perf_counter() + self._limit
        if self._synced != self._version:
            self._sync()
        huge = self._size > self._huge
        target = huge_scaled(wrench, self._size, self._huge)
        b = self._rs * target
        try:
            got = None if huge else self._branched(target, b, deadline)
            if got is None and not huge and not self._infeasible:
                got = self._exact_mip(target, b, deadline)
            if got is None:
                got = self._elastic(target, b, deadline, huge)
        except ThrustAllocError as exc:
            self._models.reset()
            got = self._failed(f"HiGHS: {exc}", 0)
        return got

    def _answer(self, u: FloatArray, on: NDArray[np.bool_]) -> tuple[FloatArray | None, str]:
        """On-times (s) of duty cycles ``u`` with valves ``on``, or None and why not."""
        tp = u * self.period
        bad = np.where(on, (tp < self._lo_snap) | (tp > self._hi_snap), u > SNAP)
        if bad.any():
            return None, "the solver's duty cycles break the on-time rows"
        t = np.clip(tp, self._least, self._hi_t)
        t[~on] = 0.0
        why = ontime_violations(t, self._least, self._hi_t, self._config.names)
        if not why and self._cap is not None and np.count_nonzero(t) > self._cap:
            why = f"{np.count_nonzero(t)} thrusters fire, more than max_firing = {self._cap}"
        return (None, why) if why else (t, "")

    def _done(
        self, t: FloatArray, status: Status, gap: float, its: int, message: str, by: str = "highs"
    ) -> Answer:
        u = t / self.period
        self._start = np.concatenate((u, (t > 0).astype(float)))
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
        r = self._models.branch.solve(
            b,
            self._lo_u,
            self._hi_u,
            self._least_u,
            self._cap,
            rtol=0.5 * self.mip_gap,
            max_nodes=BRANCH_NODES,
            deadline=deadline,
            guesses=guesses,
        )
        self._infeasible = r.status is _INF
        u = None if r.x is None else np.where(r.x > SNAP, r.x, 0.0)
        if r.status is not _OPT and u is not None:
            self._start = np.concatenate((u, (u > 0).astype(float)))  # HiGHS' start
        if r.status is not _OPT and perf_counter() > deadline:
            best = "" if u is None else ", " + gap_text(self._gap(u * self.period, r.bound))
            return self._failed(
                f"time limit after {r.nodes} branch-and-bound nodes{best}", r.nodes
            )
        if r.status is not _OPT or u is None:
            return None
        t, _ = self._answer(u, u > 0)
        if t is None or not self._verdict.met(self._fr * (t / self.period), target):
            return None
        gap = self._gap(t, r.bound)
        if gap > self.mip_gap:
            return None
        return self._done(t, Status.OPTIMAL, gap, r.nodes, "", "simplex")

    def _solve(
        self, p: PreparedMILP, start: FloatArray | None, deadline: float
    ) -> MilpSolution | None:
        left = deadline - perf_counter()
        return None if left <= 0 else p.solve(start if self.warm_start else None, left)

    def _pattern(self, x: FloatArray) -> tuple[FloatArray | None, str]:
        n = self._config.n
        u = np.where(x[:n] > SNAP, x[:n], 0.0)
        return self._answer(u, x[n : 2 * n] > 0.5)

    def _exact_mip(self, target: FloatArray, b: FloatArray, deadline: float) -> Answer | None:
        self._exact.set_rows(np.arange(6), b, b)
        sol = self._solve(self._exact, self._start, deadline)
        if sol is None:
            return self._failed("time limit reached before the MILP", 0)
        if sol.status is _INF or sol.x is None:
            return None  # no pattern found: the elastic problems say how far
        t, why = self._pattern(sol.x)
        gap = math.inf if t is None else self._gap(t, sol.bound)
        if t is not None and not self._verdict.met(self._fr * (t / self.period), target):
            why = "its answer misses the demand"
        if why or gap > self.mip_gap:
            return self._failed(
                f"least-fuel MILP ({sol.raw_status}): {why or gap_text(gap)}", sol.nodes
            )
        return self._done(t, Status.OPTIMAL, gap, sol.nodes, "")  # type: ignore[arg-type]

    def _gap(self, t: FloatArray, bound: float) -> float:
        return gap_of(float(self._cost @ (t / self.period)), bound, GAP_FLOOR)

    def _elastic(self, target: FloatArray, b: FloatArray, deadline: float, huge: bool) -> Answer:
        """Least error, then least fuel at that error; certified before ``saturated``."""
        bounds = (self._lo_u, self._hi_u, self._least_u)
        start = self._start if self.warm_start else None
        r = self._near.solve(b, bounds, self._cap, start, deadline)
        if r.x is None:
            return self._failed(r.why, r.nodes)
        t, why = self._pattern(r.x)
        gap = math.inf if t is None else max(r.error_gap, self._gap(t, r.fuel_bound))
        if why or gap > self.mip_gap:
            what = "least fuel at the least error"
            return self._failed(f"{what} ({r.by}): {why or gap_text(gap)}", r.nodes)
        its, e_star, by = r.nodes, r.error, r.by
        thrusts = self._fr * (t / self.period)  # type: ignore[operator]
        check, detail = self._verdict.judge(thrusts, target, self._reach)
        if check is Check.MET:
            return self._done(t, Status.OPTIMAL, gap, its, "", by)  # type: ignore[arg-type]
        if check is Check.MISSED and r.error_bound > 2 * self._met_error:
            check = Check.OUT_OF_REACH
            detail = (
                f"no valve pattern meets it: the proved bound ({by}) on the least weighted "
                f"error is {r.error_bound * self._fr.max():.6g} N"
            )
        if check is not Check.OUT_OF_REACH:
            return self._failed(f"answer not certified: {detail}", its)
        note = f"weighted L1 impulse error {e_star * self._fr.max():.6g} N per period; {detail}"
        far = "far " if huge else ""
        message = f"demand {far}outside what the valves deliver: {note}"
        return self._done(t, Status.SATURATED, gap, its, message, by)  # type: ignore[arg-type]

    def _reach(self, wrench: FloatArray) -> ReachResult:
        """Out of reach of the continuous relaxation, by HiGHS' Farkas ray (checked)."""
        b = self._rs * wrench
        self._relax.set_rows(np.arange(6), b, b)
        ray = self._relax.farkas() if self._relax.solve().status is _INF else None
        if ray is not None:
            y = self._rs * ray
            if self._verdict.separates(y, wrench) or self._verdict.separates(-y, wrench):
                return False, None, "Farkas certificate from HiGHS, checked"
        return None

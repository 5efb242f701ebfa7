"""The ``onoff`` allocator against brute force over every valve pattern.

For each pattern (which valves fire) the least fuel is an LP with the pattern fixed,
solved by scipy's HiGHS (``linprog``); the least over all patterns is the MILP's
optimum. A pattern is skipped only with a proof that it cannot beat the best found:
a Lagrangian lower bound ``y.C + sum_i min(r_i least_i, r_i hi_i)`` (``r = c - D'y``,
``y`` the continuous LP's duals; any ``y`` gives a valid bound), or when the
continuous LP over all thrusters is already infeasible. ``THRUSTALLOC_LONG=1`` runs
1,000 demands per layout instead of the default few dozen.
"""

from __future__ import annotations

import copy
import itertools
import os
import pickle

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.allocators.lp import ERROR_ATOL, ERROR_RTOL
from thrustalloc.allocators.ontimes import OnOffAllocation, OnOffBatch

LONG = os.environ.get("THRUSTALLOC_LONG") == "1"
PERIOD, TMIN = 0.1, 0.02
FUEL_RTOL = 1e-9
#: The checks of optimality are not timed: a control loop's time limit is not theirs.
SLOW = {"time_limit": 20.0}


def _pairs(seed: int, n: int) -> ta.ThrusterConfig:
    """Random thrusters in opposed pairs (they positively span) on a 1 m box."""
    rng = np.random.default_rng(seed)
    half = rng.normal(size=(n // 2, 3))
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    dirs = np.vstack([half, -half])
    pos = rng.uniform(-1, 1, size=(n, 3))
    f_max = rng.uniform(0.5, 2.0, size=n)
    names = tuple(f"R{i}" for i in range(n))
    return ta.ThrusterConfig(names=names, positions=pos, directions=dirs, f_max=f_max)


def box12() -> ta.ThrusterConfig:
    """An RCS box: 4 quads of 3 thrusters (up, down, tangential) on the side edges of a cube."""
    pos, dirs, names = [], [], []
    for q, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        tangent = np.array([-sy, sx, 0.0]) / np.sqrt(2) * (1 if q % 2 == 0 else -1)
        for k, e in enumerate([np.array([0, 0, 1.0]), np.array([0, 0, -1.0]), tangent]):
            pos.append(np.array([sx, sy, 0.0]) * 0.5)
            dirs.append(e)
            names.append(f"Q{q + 1}{'abc'[k]}")
    return ta.ThrusterConfig(
        names=tuple(names), positions=np.array(pos), directions=np.array(dirs), f_max=0.5
    )


LAYOUTS = {"pairs8": lambda: _pairs(11, 8), "pairs10": lambda: _pairs(12, 10), "box12": box12}
COUNTS = {"pairs8": 25, "pairs10": 25, "box12": 20}


def demands(cfg: ta.ThrusterConfig, k: int, seed: int) -> np.ndarray:
    """Sparse duty cycles: two in three keep the minimum on-time, the rest need not."""
    rng = np.random.default_rng(seed)
    mask = rng.uniform(size=(k, cfg.n)) < 0.6
    kept = rng.uniform(TMIN / PERIOD, 0.8, size=(k, cfg.n))
    free = rng.uniform(0, 0.6, size=(k, cfg.n))
    u = np.where((np.arange(k) % 3 < 2)[:, None], kept, free) * mask
    return (u * cfg.f_max) @ cfg.D.T


def brute(cfg, C, tmin=TMIN, period=PERIOD, lo=None, hi=None, cap=None, w=None):
    """Least weighted fuel (N) over every valve pattern; inf when none meets ``C``."""
    n, fr = cfg.n, cfg.f_max
    D = cfg.D * fr  # per unit duty cycle
    c = (np.ones(n) if w is None else np.asarray(w)) * fr
    mu = np.broadcast_to(np.asarray(tmin, float) / period, (n,))
    lo = np.zeros(n) if lo is None else np.asarray(lo) / fr
    hi = np.ones(n) if hi is None else np.asarray(hi) / fr
    forced = lo > 0
    least = np.where(forced & (hi < mu), lo, np.maximum(lo, mu))
    rel = linprog(c, A_eq=D, b_eq=C, bounds=list(zip(lo, hi)), method="highs")
    if rel.status == 2:
        return np.inf  # not even the continuous relaxation meets it
    assert rel.status == 0
    r = c - D.T @ rel.eqlin.marginals
    per = np.minimum(r * least, r * hi)
    pats = []
    for m in itertools.product([False, True], repeat=n):
        m = np.array(m)
        if (forced & ~m).any() or (least[m] > hi[m]).any():
            continue
        if cap is not None and m.sum() > max(cap, forced.sum()):
            continue
        pats.append((float(rel.eqlin.marginals @ C + per[m].sum()), m))
    pats.sort(key=lambda p: p[0])
    best = np.inf
    for bound, m in pats:
        if bound >= best * (1 - 1e-12):
            break
        best = min(best, _pattern_fuel(D[:, m], C, c[m], least[m], hi[m]))
    return best


def _pattern_fuel(Ds, C, c, least, hi) -> float:
    """Least fuel with the valves of one pattern firing (each within its bounds), or inf.

    Columns that are independent leave one solution: solved and checked directly;
    otherwise an LP (scipy's HiGHS).
    """
    k = Ds.shape[1]
    if k == 0:
        return 0.0 if not np.any(C) else np.inf
    if np.linalg.matrix_rank(Ds) == k:
        u = np.linalg.lstsq(Ds, C, rcond=None)[0]
        met = np.abs(Ds @ u - C).max() <= 1e-10 * max(1.0, np.abs(C).max())
        inside = np.all(u >= least - 1e-12) and np.all(u <= hi + 1e-12)
        return float(c @ u) if met and inside else np.inf
    res = linprog(c, A_eq=Ds, b_eq=C, bounds=list(zip(least, hi)), method="highs")
    return float(res.fun) if res.status == 0 else np.inf


def check_rules(a: OnOffAllocation, tmin=TMIN, period=PERIOD, held=()) -> None:
    """On-times in {0} U [tmin, period], thrusts their period averages."""
    t = a.on_times
    tmin = np.broadcast_to(tmin, t.shape)
    free = np.ones(t.shape, bool)
    free[list(held)] = False
    assert np.all((t >= 0) & (t <= period))
    assert np.all((t[free] == 0) | (t[free] >= tmin[free])), t
    np.testing.assert_allclose(a.thrusts, a.config.f_max * t / period, rtol=1e-15, atol=0)


def _fuel(a) -> float:
    return float(a.thrusts.sum())


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_least_fuel_is_that_of_brute_force(layout):
    cfg = LAYOUTS[layout]()
    alloc = ta.allocator("onoff", cfg, period=PERIOD, min_on_time=TMIN, **SLOW)
    W = demands(cfg, 1000 if LONG else COUNTS[layout], seed=len(layout))
    seen = set()
    for k, C in enumerate(W):
        best = brute(cfg, C)
        a = alloc.allocate(C)
        check_rules(a)
        seen.add(a.status.value)
        if np.isfinite(best):
            assert a.status is ta.Status.OPTIMAL, (k, a.message)
            assert a.gap <= alloc.mip_gap
            assert abs(_fuel(a) - best) <= FUEL_RTOL * best + 1e-12, (k, _fuel(a), best)
            assert np.abs(a.residual).max() <= 1e-8 * np.abs(cfg.D).max() * cfg.f_max.max()
        else:  # the relaxation meets it, no pattern does: certified by the MILP's bound
            assert a.status is ta.Status.SATURATED, (k, a.message)
    assert "optimal" in seen


def test_bang_mode_and_per_thruster_minimum_against_brute_force():
    cfg = LAYOUTS["pairs8"]()
    tmin = np.linspace(0.01, 0.04, cfg.n)
    per = ta.allocator("onoff", cfg, min_on_time=tmin, **SLOW)
    bang = ta.allocator("onoff", cfg, mode="bang", **SLOW)
    rng = np.random.default_rng(5)
    # bang-bang: attainable impulses are the 2^n pattern sums; take some of them
    patterns = rng.uniform(size=(8, cfg.n)) < 0.4
    for C in np.vstack([demands(cfg, 8, 3), (patterns * cfg.f_max) @ cfg.D.T]):
        a = per.allocate(C)
        check_rules(a, tmin)
        best = brute(cfg, C, tmin)
        if np.isfinite(best):
            assert a.status is ta.Status.OPTIMAL, a.message
            assert abs(_fuel(a) - best) <= FUEL_RTOL * best + 1e-12
        b = bang.allocate(C)
        assert set(np.unique(b.on_times)) <= {0.0, PERIOD}
        best_bang = brute(cfg, C, PERIOD)
        if np.isfinite(best_bang):
            assert b.status is ta.Status.OPTIMAL, b.message
            assert abs(_fuel(b) - best_bang) <= FUEL_RTOL * best_bang + 1e-12
        else:
            assert b.status is ta.Status.SATURATED, b.message


def test_bang_mode_nearest_impulse_is_the_least_error_of_all_patterns():
    """Out of reach of bang-bang valves: each pattern is one impulse, enumerated here."""
    cfg = LAYOUTS["pairs8"]()
    alloc = ta.allocator("onoff", cfg, mode="bang", **SLOW)
    wv = wrench_weights(cfg)
    P = np.array(list(itertools.product([0.0, 1.0], repeat=cfg.n)))
    made = (P * cfg.f_max) @ cfg.D.T
    fuel = P @ cfg.f_max
    for C in demands(cfg, 6, 9):
        a = alloc.allocate(C)
        err = np.abs((made - C) * wv).sum(axis=1)
        e_star = err.min()
        assert e_star > 0 and a.status is ta.Status.SATURATED, a.message
        assert np.abs(a.residual * wv).sum() == pytest.approx(e_star, rel=1e-9)
        bound = e_star * (1 + ERROR_RTOL) + ERROR_ATOL * cfg.f_max.max()
        assert _fuel(a) == pytest.approx(fuel[err <= bound].min(), rel=1e-9)
        assert "proved bound" in a.message


def test_the_cap_on_firing_thrusters_against_brute_force():
    cfg = LAYOUTS["pairs8"]()
    for cap in (4, 6):
        alloc = ta.allocator("onoff", cfg, max_firing=cap, **SLOW)
        for C in demands(cfg, 8, 21):
            a = alloc.allocate(C)
            assert np.count_nonzero(a.on_times) <= cap
            check_rules(a)
            best = brute(cfg, C, cap=cap)
            if np.isfinite(best):
                assert a.status is ta.Status.OPTIMAL, a.message
                assert abs(_fuel(a) - best) <= FUEL_RTOL * best + 1e-12
            else:
                assert a.status is ta.Status.SATURATED, a.message


def test_weights_against_brute_force():
    cfg = LAYOUTS["pairs8"]()
    w = np.linspace(1.0, 3.0, cfg.n)
    alloc = ta.allocator("onoff", cfg, weights=w, **SLOW)
    for C in demands(cfg, 8, 4):
        a = alloc.allocate(C)
        best = brute(cfg, C, w=w)
        if np.isfinite(best):
            assert a.status is ta.Status.OPTIMAL
            assert abs(float(w @ a.thrusts) - best) <= FUEL_RTOL * best + 1e-12


def test_out_of_reach_and_huge_demands_are_certified_saturated():
    cfg = LAYOUTS["box12"]()
    alloc = ta.allocator("onoff", cfg, **SLOW)
    lp = ta.allocator("lp", cfg)
    rng = np.random.default_rng(2)
    for C in rng.normal(size=(6, 6)) * 3 * np.abs(cfg.D).sum(axis=1).max() * cfg.f_max.max():
        a, ref = alloc.allocate(C), lp.allocate(C)
        assert ref.status is ta.Status.SATURATED
        assert a.status is ta.Status.SATURATED, a.message
        check_rules(a)
        assert a.gap <= alloc.mip_gap
    huge = alloc.allocate([1e9, 0, 0, 0, 0, -1e9])
    assert huge.status is ta.Status.SATURATED and "far outside" in huge.message
    check_rules(huge)


def test_tiny_and_zero_demands():
    cfg = ta.load_config("paper16")
    alloc = ta.allocator("onoff", cfg, **SLOW)
    zero = alloc.allocate(np.zeros(6))
    assert zero.status is ta.Status.OPTIMAL and not zero.on_times.any() and zero.gap == 0
    # below one minimum impulse: met exactly by opposed pulses (brute force agrees)
    a = alloc.allocate([0, 0, 0, 1e-5, 0, 0])
    check_rules(a)
    assert a.status is ta.Status.OPTIMAL
    sub = cfg.subset(list(range(8)))  # the in-plane thrusters suffice for a pure Fx
    assert abs(_fuel(a) - brute(sub, np.array([0, 0, 0, 1e-5, 0, 0]))) <= 1e-9 * _fuel(a)


def test_per_cycle_limits_off_and_stuck_thrusters():
    cfg = LAYOUTS["pairs8"]()
    fr = cfg.f_max
    alloc = ta.allocator("onoff", cfg, **SLOW)
    lo, hi = np.zeros(cfg.n), fr.copy()
    hi[0] = 0.0  # off
    lo[3] = hi[3] = 0.1 * fr[3]  # stuck at 10 ms of pulse: below the minimum on-time
    lo[5] = hi[5] = 0.5 * fr[5]  # stuck at 50 ms
    alloc.set_limits(lo, hi)
    for C in demands(cfg, 6, 8):
        a = alloc.allocate(C)
        assert a.on_times[0] == 0.0
        assert a.on_times[3] == lo[3] / fr[3] * PERIOD and a.thrusts[3] == lo[3]
        assert a.on_times[5] == pytest.approx(0.05, abs=1e-17) and a.thrusts[5] == lo[5]
        check_rules(a, held=(3, 5))
        best = brute(cfg, C, lo=lo, hi=hi)
        if np.isfinite(best):
            assert a.status is ta.Status.OPTIMAL, a.message
            assert abs(_fuel(a) - best) <= FUEL_RTOL * best + 1e-12
        else:
            assert a.status is ta.Status.SATURATED, a.message
    alloc.reset_limits()
    back = [alloc.allocate(C) for C in demands(cfg, 6, 8)]
    assert any(a.on_times[0] > 0 for a in back)  # thruster 0 fires again


def test_time_limit_gives_failed_with_the_f_min_command():
    cfg = LAYOUTS["box12"]()
    alloc = ta.allocator("onoff", cfg, time_limit=1e-9)
    outcomes = set()
    for C in demands(cfg, 5, 1):
        a = alloc.allocate(C)
        outcomes.add(a.status)
        if a.status is ta.Status.FAILED:
            assert "time limit" in a.message and np.array_equal(a.thrusts, cfg.f_min)
            assert np.isnan(a.gap)
        else:  # the relaxation's own optimum, proved without the MILP
            assert a.status is ta.Status.OPTIMAL and a.iterations == 0 and a.gap <= 1e-9
    assert ta.Status.FAILED in outcomes


def test_warm_and_cold_starts_give_the_same_fuel():
    cfg = LAYOUTS["pairs10"]()
    warm = ta.allocator("onoff", cfg, **SLOW)
    cold = ta.allocator("onoff", cfg, warm_start=False, **SLOW)
    for C in demands(cfg, 10, 31):
        a, b = warm.allocate(C), cold.allocate(C)
        assert a.status is b.status
        assert _fuel(a) == pytest.approx(_fuel(b), rel=1e-9)


def trajectory(cfg: ta.ThrusterConfig, k: int, seed: int) -> np.ndarray:
    """A slow random walk of attainable demands, as a control loop asks them period by period."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0, 0.3, cfg.n) * cfg.f_max
    out = np.empty((k, 6))
    for i in range(k):
        f = np.clip(f + rng.normal(0, 0.002, cfg.n) * cfg.f_max, 0, 0.6 * cfg.f_max)
        out[i] = cfg.D @ f
    return out


def _milp_fuel(cfg: ta.ThrusterConfig, C: np.ndarray) -> float:
    """Least fuel (N) by scipy's HiGHS MILP on ``[u, z]``: the same problem, another solver."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    n, fr, mu = cfg.n, cfg.f_max, TMIN / PERIOD
    eye, zero = np.eye(n), np.zeros((6, n))
    rows = [
        LinearConstraint(np.hstack([cfg.D * fr, zero]), C, C),
        LinearConstraint(np.hstack([eye, -eye]), -np.inf, 0.0),  # u <= z
        LinearConstraint(np.hstack([eye, -mu * eye]), 0.0, np.inf),  # u >= mu z
    ]
    integrality = np.r_[np.zeros(n), np.ones(n)]
    res = milp(
        np.r_[fr, np.zeros(n)],
        constraints=rows,
        integrality=integrality,
        bounds=Bounds(0, 1),
        options={"mip_rel_gap": 1e-10},
    )
    assert res.status == 0
    return float(res.fun)


def test_warm_starts_give_the_least_fuel_of_cold_starts_along_a_trajectory():
    """200 periods of a control loop on paper16: the previous pattern first changes no fuel."""
    cfg = ta.load_config("paper16")
    warm = ta.allocator("onoff", cfg, **SLOW)
    cold = ta.allocator("onoff", cfg, warm_start=False, **SLOW)
    for k, C in enumerate(trajectory(cfg, 200, 5)):
        a, b = warm.allocate(C), cold.allocate(C)
        assert a.status is b.status is ta.Status.OPTIMAL
        assert a.gap <= 1e-9 and b.gap <= 1e-9
        assert _fuel(a) == pytest.approx(_fuel(b), rel=FUEL_RTOL)
        check_rules(a)
        if k % 40 == 0:  # and both are the least fuel of HiGHS' MILP (its tolerances)
            assert _fuel(a) == pytest.approx(_milp_fuel(cfg, C), rel=1e-7)


def test_copies_batches_and_pickles():
    cfg = ta.load_config("paper16")
    alloc = ta.allocator("onoff", cfg, min_on_time=0.03, max_firing=8, **SLOW)
    alloc.set_limits(f_max={"T1": 0.0})
    W = ta.load_demands("paper-table1").wrenches
    for other in (pickle.loads(pickle.dumps(alloc)), copy.deepcopy(alloc)):
        assert other.options == alloc.options and np.array_equal(other.limits[1], alloc.limits[1])
        for w in W:
            a, b = alloc.allocate(w), other.allocate(w)
            assert a.status is b.status and _fuel(a) == pytest.approx(_fuel(b), rel=1e-9)
    batch = alloc.allocate_batch(W)
    assert isinstance(batch, OnOffBatch) and batch.on_times.shape == (5, 16)
    assert not batch.on_times.flags.writeable
    row = pickle.loads(pickle.dumps(batch))[2]
    assert isinstance(row, OnOffAllocation) and np.array_equal(row.on_times, batch.on_times[2])
    a = pickle.loads(pickle.dumps(alloc.allocate(W[0])))
    assert isinstance(a, OnOffAllocation) and a.on_times[0] == 0 and a.gap <= 1e-9
    with pytest.raises(ValueError, match="read-only"):
        a.on_times[1] = 1.0


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"period": 0.0}, "period must be a positive"),
        ({"min_on_time": 0.2}, "min_on_time of T1 is 0.2 s"),
        ({"min_on_time": [0.01, 0.02]}, r"expected a number or shape \(16,\)"),
        ({"mode": "pwm"}, "unknown mode 'pwm'"),
        ({"max_firing": 0}, r"max_firing must be an integer in \[1, 16\]"),
        ({"mip_gap": -1}, "mip_gap must be a number"),
        ({"time_limit": float("nan")}, "time_limit must be a positive"),
        ({"warm_start": 1}, "warm_start must be True or False"),
    ],
)
def test_bad_options_say_what_to_give(options, match):
    with pytest.raises(ta.OptionError, match=match):
        ta.allocator("onoff", ta.load_config("paper16"), **options)


def test_compare_runs_it_through_the_registry(capsys):
    from thrustalloc.cli import main

    assert main(["compare", "--allocators", "onoff,lp", "paper16"]) == 0
    out = capsys.readouterr().out
    assert "onoff" in out and "lp" in out


def test_simulate_takes_it_through_the_registry_with_its_valve_timing():
    """``simulate`` runs it with the scenario's control period and fires its on-times."""
    from thrustalloc.sim import default_scenario, simulate

    sc = default_scenario(duration=3.0)
    (r,) = simulate(sc, allocators=["onoff"])
    assert r.allocator == "onoff" and r.statuses["failed"] == 0
    rec, fr = r.record, sc.layout.f_max
    np.testing.assert_allclose(rec.impulse, rec.on_times * fr, rtol=1e-12, atol=1e-18)
    t = rec.on_times
    assert np.all((t == 0) | (t >= TMIN * (1 - 1e-12))) and np.all(t <= sc.control_period)


@pytest.mark.parametrize(
    "name",
    [
        "thrustalloc.allocators.onoff",
        "thrustalloc.allocators.onoff_models",
        "thrustalloc.allocators.ontimes",
        "thrustalloc.solvers.branch",
    ],
)
def test_examples_run(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(name), verbose=False)
    assert result.attempted > 0 and result.failed == 0, (name, result)


def test_nearest_impulse_by_branch_and_bound_and_by_highs_agree():
    """The compiled search of the nearest impulse and HiGHS' MILPs (node budget 0)."""
    from thrustalloc.allocators.onoff_models import OnOffModels
    from thrustalloc.allocators.onoff_nearest import NearestImpulse

    cfg = LAYOUTS["box12"]()
    fr, n = cfg.f_max, cfg.n
    rs = wrench_weights(cfg) / fr.max()
    M, cost, mu = rs[:, None] * cfg.D * fr, fr / fr.max(), np.full(n, TMIN / PERIOD)
    models = OnOffModels.build(M, cost, mu, None, 1e-9)
    models.set_limits(np.zeros(n), np.ones(n), np.zeros(n), None)
    met = 1e-12
    bounds = (np.zeros(n), np.ones(n), mu)
    compiled = NearestImpulse(models, M, 1e-9, met, 3000)
    highs = NearestImpulse(models, M, 1e-9, met, 0)
    rng = np.random.default_rng(3)
    for C in rng.normal(size=(5, 6)) * 2 * np.abs(cfg.D).sum(axis=1).max() * fr.max():
        b = rs * C
        a = compiled.solve(b, bounds, None, None, np.inf)
        h = highs.solve(b, bounds, None, None, np.inf)
        assert (a.by, h.by) == ("simplex", "highs") and a.why == h.why == ""
        assert a.error == pytest.approx(h.error, rel=1e-8)
        assert a.error_bound > 0 and a.error_gap <= 1e-9
        ua, uh = a.x[:n], h.x[:n]
        assert float(cost @ ua) == pytest.approx(float(cost @ uh), rel=1e-7)
        for u in (ua, uh):
            on = u > 1e-8
            assert np.all(u[on] >= mu[on] - 1e-9) and np.all(u <= 1 + 1e-9)

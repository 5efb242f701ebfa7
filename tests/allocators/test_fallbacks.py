"""Answers you can fly: every reproduction of a lying status or a crash, as a test.

Huge and far demands, garbage from a backend, a backend poisoned by a bad problem,
HiGHS' time limit over a long run, the verdict's certificates. References are computed
independently with scipy's HiGHS (``scipy.optimize.linprog``).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators.verdict import Check, Verdict, wrench_scale
from thrustalloc.solvers import LP, Solution, SolverStatus, get_backend

HUGE = [
    [0, 0, 0, 4e18, 0, 0],
    [0, 0, 0, 1e19, 0, 0],
    [1.7e308] * 6,
    [0, 0, 0, 1e8, 0, 0],
    [0, 0, 0, 1e15, 0, 0],
    [0, 0, 0, -1e308, 0, 0],
    [1e300, -1e300, 5e299, 1e308, -1e308, 1e-300],
]


def _in_limits(cfg: ta.ThrusterConfig, thrusts: np.ndarray) -> bool:
    slack = 1e-9 * cfg.f_max
    return bool(np.all(thrusts >= cfg.f_min - slack) and np.all(thrusts <= cfg.f_max + slack))


def _reachable(cfg: ta.ThrusterConfig, wrench: np.ndarray) -> bool:
    res = linprog(
        np.zeros(cfg.n),
        A_eq=cfg.D,
        b_eq=wrench,
        bounds=list(zip(cfg.f_min, cfg.f_max)),
        method="highs",
    )
    assert res.status in (0, 2)
    return res.status == 0


@pytest.mark.parametrize("name", ["lp", "qp"])
@pytest.mark.parametrize("wrench", HUGE)
def test_huge_demands_are_saturated_with_finite_bounded_thrusts(paper16, name, wrench):
    result = ta.allocator(name, paper16).allocate(wrench)
    assert result.status is ta.Status.SATURATED, result.message
    assert np.all(np.isfinite(result.thrusts))
    assert _in_limits(paper16, result.thrusts)
    assert "direction" in result.message


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_a_huge_demand_gets_the_saturated_answer_of_its_direction(paper16, name):
    alloc = ta.allocator(name, paper16)
    direction = np.array([0.3, -0.1, 0.2, 1.0, 0.5, -0.7])
    answers = [alloc.allocate(direction * k).thrusts for k in (1e6, 1e19, 1e300)]
    for a in answers[1:]:
        np.testing.assert_allclose(a, answers[0], rtol=0, atol=1e-12)


def test_lp_saturated_answer_for_far_fx_pushes_the_reachable_force(paper16):
    """Fx >= 1e8 used to command zero thrust: the slack on e* swamped 0.08 N."""
    lp = ta.allocator("lp", paper16)
    for fx in (0.2, 1e3, 1e8, 1e15, 4e18, 1e19):
        result = lp.allocate([0, 0, 0, fx, 0, 0])
        assert result.status is ta.Status.SATURATED
        # T1 and T2 are the only +x thrusters (0.04 N each): the nearest wrench is 0.08 N
        assert result.achieved[3] == pytest.approx(0.08, abs=1e-9), fx
        assert result.fuel == pytest.approx(0.08, abs=1e-9), fx
        np.testing.assert_allclose(result.achieved[[0, 1, 2, 4, 5]], 0, atol=1e-9)


@pytest.mark.parametrize("fx", [1e8, 1e15])
def test_qp_far_out_of_reach_is_saturated_within_limits(paper16, fx):
    result = ta.allocator("qp", paper16).allocate([0, 0, 0, fx, 0, 0])
    assert result.status is ta.Status.SATURATED
    assert _in_limits(paper16, result.thrusts)
    assert result.achieved[3] == pytest.approx(0.08, abs=1e-6)


@pytest.mark.parametrize("name", ["pinv", "nullspace"])
def test_closed_forms_never_return_nan_as_an_answer(paper16, name):
    alloc = ta.allocator(name, paper16)
    for wrench in HUGE:
        result = alloc.allocate(wrench)
        assert result.status in (ta.Status.OUT_OF_LIMITS, ta.Status.FAILED)
        assert np.all(np.isfinite(result.thrusts))
        if result.status is ta.Status.FAILED:
            np.testing.assert_array_equal(result.thrusts, paper16.f_min)
        assert np.isfinite(result.fuel) and np.all(np.isfinite(result.residual))


# ---------------------------------------------------------------- garbage from a backend
def _inject(alloc: ta.Allocator, stage: int, problem: int, make_x) -> list[int]:
    """Make one prepared problem of one backend return ``make_x(n)`` as optimal."""
    prepared = alloc._stages[stage].problems[problem]
    # the lp allocator's one-call form of its phases would bypass the injected solve
    getattr(alloc, "_elastic", {}).pop(alloc._stages[stage].backend, None)
    if stage == 0 and hasattr(alloc, "_chain0"):
        alloc._chain0 = None
        alloc._hot = None  # and allocate()'s own call of it
    calls = []

    def solve(**_: object) -> Solution:
        calls.append(1)
        x = make_x(prepared.n)
        return Solution(x, SolverStatus.OPTIMAL, np.nan, 0, 0.0, prepared.backend, "optimal")

    prepared.solve = solve
    prepared.solve_x = lambda **_: solve().x  # the fast paths too
    return calls


GARBAGE = {
    "nan": lambda n: np.full(n, np.nan),
    "inf": lambda n: np.full(n, np.inf),
    "zero": lambda n: np.zeros(n),
    "short": lambda n: np.zeros(n - 1),
    "above f_max": lambda n: np.full(n, 2.0),
    "huge": lambda n: np.full(n, 1e306),
}


@pytest.mark.parametrize("kind", list(GARBAGE))
@pytest.mark.parametrize("name", ["lp", "qp"])
def test_garbage_from_the_first_backend_goes_to_the_next(paper16, table1, name, kind):
    alloc = ta.allocator(name, paper16)
    fresh = ta.allocator(name, paper16, fallbacks=())
    calls = _inject(alloc, 0, 0, GARBAGE[kind])
    for wrench in table1.wrenches[[0, 2, 3]]:
        result = alloc.allocate(wrench)
        assert result.status is ta.Status.OPTIMAL, result.fallback_reason
        assert result.backend == alloc.chain[1]
        assert result.fallback_reason.startswith(alloc.chain[0] + ":")
        assert _in_limits(paper16, result.thrusts)
        ref = fresh.allocate(wrench)
        assert result.fuel == pytest.approx(ref.fuel, rel=1e-6, abs=1e-9)
    assert calls


def test_every_backend_failing_commands_f_min_and_says_so(paper16):
    lp = ta.allocator("lp", paper16, fallbacks=["highs"])
    assert lp.chain == ("simplex", "highs")
    _inject(lp, 0, 0, GARBAGE["nan"])
    _inject(lp, 1, 0, GARBAGE["zero"])
    result = lp.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    assert result.status is ta.Status.FAILED
    np.testing.assert_array_equal(result.thrusts, paper16.f_min)
    assert "f_min" in result.message
    assert "simplex:" in result.message and "highs:" in result.message
    assert "not finite" in result.fallback_reason


def test_a_backend_that_raises_is_followed_by_the_next(paper16):
    qp = ta.allocator("qp", paper16)
    prepared = qp._stages[0].problems[0]

    def boom(**_: object) -> Solution:
        raise ta.BackendError("daqp: boom")

    prepared.solve = prepared.solve_x = boom
    result = qp.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    assert result.status is ta.Status.OPTIMAL
    assert result.backend == "qpsolvers:quadprog"
    assert "boom" in result.fallback_reason


def test_a_saturated_claim_for_a_reachable_demand_is_not_believed(paper16):
    """A backend's within-limit answer that misses a reachable demand is rejected."""
    qp = ta.allocator("qp", paper16)
    _inject(qp, 0, 0, lambda n: np.full(n, 0.5))  # u = 0.5: 0.02 N each, in limits
    demand = paper16.D @ np.linspace(0.0, 0.03, paper16.n)
    assert _reachable(paper16, demand)
    result = qp.allocate(demand)
    assert result.status is ta.Status.OPTIMAL
    assert result.backend == "qpsolvers:quadprog"
    assert "within reach" in result.fallback_reason


def test_lp_on_daqp_is_not_poisoned_by_a_huge_demand(paper16, table1):
    lp = ta.allocator("lp", paper16, backend="daqp", fallbacks=())
    fresh = ta.allocator("lp", paper16, backend="daqp", fallbacks=())
    bad = lp.allocate([1.7e308] * 6)
    assert bad.status is ta.Status.SATURATED
    for wrench in table1.wrenches:
        result, ref = lp.allocate(wrench), fresh.allocate(wrench)
        assert result.status is ta.Status.OPTIMAL
        assert np.all(np.isfinite(result.thrusts))
        assert result.fuel == pytest.approx(ref.fuel, rel=1e-7)


def test_daqp_reset_rebuilds_a_clean_workspace():
    problem = LP([1.0, 2.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0.0, 0.0], ub=[1.0, 1.0])
    prepared = get_backend("daqp").prepare(problem)
    assert prepared.solve(b_eq=[5.0]).status is SolverStatus.INFEASIBLE
    prepared.reset()
    sol = prepared.solve(b_eq=[0.5])
    assert sol.status is SolverStatus.OPTIMAL
    np.testing.assert_allclose(sol.x, [0.5, 0.0], atol=1e-8)


# ---------------------------------------------------------------- limits per call
def test_highs_time_limit_applies_per_solve_not_per_instance():
    rng = np.random.default_rng(0)
    n, m = 30, 10
    A = rng.normal(size=(m, n))
    problem = LP(np.ones(n), A_eq=A, b_eq=np.zeros(m), lb=np.zeros(n), ub=np.ones(n))
    prepared = get_backend("highs").prepare(problem, time_limit=0.02)
    statuses = set()
    for k in range(1500):
        b = A @ rng.uniform(0, 1, n) * (3.0 if k % 2 else 1.0)  # half out of reach
        statuses.add(prepared.solve(b_eq=b).status)
    assert prepared._h.getRunTime() > 0.02  # the instance ran longer than one limit
    assert statuses == {SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE}


def test_lp_with_a_short_time_limit_never_fails_on_out_of_reach_demands(paper16):
    lp = ta.allocator("lp", paper16, backend="highs", solver_settings={"time_limit": 0.01})
    rng = np.random.default_rng(3)
    demands = (paper16.D @ (rng.uniform(0, 1, (paper16.n, 300)) * paper16.f_max[:, None])).T * 4
    results = [lp.allocate(w) for w in demands]
    assert {r.status for r in results} <= {ta.Status.SATURATED, ta.Status.OPTIMAL}
    assert sum(r.status is ta.Status.SATURATED for r in results) > 200
    assert all(r.backend == "highs" and not r.fallback_reason for r in results)
    assert lp._stages[0].problems[1]._h.getRunTime() > 0.01


# ---------------------------------------------------------------- the verdict itself
def test_verdict_certifies_out_of_reach_only_when_no_thrusts_meet_the_demand():
    rng = np.random.default_rng(7)
    cfg = ta.load_config("paper16")
    verdict = Verdict(cfg, cfg.f_min, cfg.f_max)
    certified = 0
    for _ in range(200):
        wrench = cfg.D @ (rng.uniform(0, 3.0, cfg.n) * cfg.f_max)
        if verdict.out_of_reach(wrench):
            certified += 1
            assert not _reachable(cfg, wrench)
    assert certified > 20


def test_verdict_judges_shape_finiteness_limits_and_wrench():
    cfg = ta.load_config("paper16")
    verdict = Verdict(cfg, cfg.f_min, cfg.f_max)
    f = np.full(cfg.n, 0.01)
    assert verdict.judge(f, cfg.D @ f)[0] is Check.MET
    assert verdict.judge(f[:-1], cfg.D @ f)[0] is Check.WRONG_SHAPE
    assert verdict.judge(np.full(cfg.n, np.nan), cfg.D @ f)[0] is Check.NOT_FINITE
    g = f.copy()
    g[3] = 0.05
    check, detail = verdict.judge(g, cfg.D @ g)
    assert check is Check.OUT_OF_LIMITS and "T4" in detail
    off = cfg.D @ f
    off[0] += 10 * 1e-8 * wrench_scale(cfg)
    assert verdict.judge(f, off)[0] is Check.MISSED
    far = cfg.D @ f + [0, 0, 0, 1.0, 0, 0]
    assert verdict.judge(f, far)[0] is Check.OUT_OF_REACH


def test_verdict_uses_the_limits_it_was_given():
    cfg = ta.load_config("paper16")
    tight = Verdict(cfg, cfg.f_min, cfg.f_max / 2)
    f = np.full(cfg.n, 0.03)
    assert tight.judge(f, cfg.D @ f)[0] is Check.OUT_OF_LIMITS


# ---------------------------------------------------------------- no memory of past calls
@pytest.mark.parametrize("name", ["lp", "qp"])
def test_an_answer_depends_on_the_demand_alone(paper16, name):
    """Warm starts never change an answer: same as a fresh solve, call after call."""
    rng = np.random.default_rng(21)
    f = rng.uniform(0, 0.3, paper16.n) * paper16.f_max
    walk = []
    for _ in range(300):  # a trajectory that crosses the attainable boundary
        f = f + rng.normal(0, 0.05, paper16.n) * paper16.f_max
        walk.append(paper16.D @ np.clip(f, -0.5 * paper16.f_max, 1.5 * paper16.f_max))
    warm, cold = ta.allocator(name, paper16), ta.allocator(name, paper16)
    atol = 1e-15 if name == "lp" else 1e-9 * paper16.f_max.max()
    statuses = set()
    for wrench in walk:
        a = warm.allocate(wrench)
        for stage in cold._stages:
            stage.reset()
        b = cold.allocate(wrench)
        statuses.add(a.status)
        assert a.status is b.status
        np.testing.assert_allclose(a.thrusts, b.thrusts, rtol=0, atol=atol)
    assert statuses == {ta.Status.OPTIMAL, ta.Status.SATURATED}


# ---------------------------------------------------------------- at the boundary
def _boundary_layout() -> ta.ThrusterConfig:
    rng = np.random.default_rng(27)
    dirs = rng.normal(size=(12, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pos = rng.uniform(-1, 1, size=(12, 3))
    f_min = np.where(rng.random(12) < 0.5, 0.3, 0.0)
    return ta.ThrusterConfig(
        names=[f"R{i}" for i in range(12)], positions=pos, directions=dirs, f_max=1.0, f_min=f_min
    )


def _boundary_point(cfg: ta.ThrusterConfig, d: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre of the attainable set and how far along ``d`` its boundary is."""
    c0 = cfg.D @ (0.5 * (cfg.f_min + cfg.f_max))
    res = linprog(
        np.r_[np.zeros(cfg.n), -1],
        A_eq=np.hstack([cfg.D, -d[:, None]]),
        b_eq=c0,
        bounds=[*zip(cfg.f_min, cfg.f_max), (0, None)],
        method="highs",
    )
    assert res.status == 0
    return c0, float(res.x[-1])


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_demands_at_the_boundary_get_true_statuses(name):
    cfg = _boundary_layout()
    alloc = ta.allocator(name, cfg)
    rng = np.random.default_rng(27)
    seen = set()
    for _ in range(12):
        d = rng.normal(size=6)
        d /= np.linalg.norm(d)
        c0, t = _boundary_point(cfg, d)
        for factor in (1 - 1e-5, 1 - 1e-9, 1 + 1e-7, 1 + 1e-4):
            wrench = c0 + factor * t * d
            result = alloc.allocate(wrench)
            seen.add(result.status)
            assert result.valid, (factor, result.message, result.fallback_reason)
            assert _in_limits(cfg, result.thrusts)
            if factor < 1:  # strictly inside: an exact answer exists
                assert result.status is ta.Status.OPTIMAL, (factor, result.message)
            if result.status is ta.Status.SATURATED:
                assert not _reachable(cfg, wrench)
    assert seen == {ta.Status.OPTIMAL, ta.Status.SATURATED}


def test_a_farkas_ray_from_highs_is_checked_not_believed():
    cfg = _boundary_layout()
    lp = ta.allocator("lp", cfg)
    d = np.ones(6) / np.sqrt(6)
    c0, t = _boundary_point(cfg, d)
    outside = c0 + (1 + 1e-7) * t * d
    found = lp._reach_solve(outside)
    assert found is not None and found[0] is False
    assert found[2] == (None, "Farkas certificate from highs, checked")
    inside = c0 + (1 - 1e-7) * t * d
    found = lp._reach_solve(inside)
    assert found is not None and found[0] is True
    assert lp._verdict.met(found[1], inside)


@pytest.mark.parametrize("name", ["lp", "qp", "pinv", "nullspace"])
def test_an_error_inside_an_allocator_gives_a_safe_failed_command(paper16, name, monkeypatch):
    alloc = ta.allocator(name, paper16)

    def broken(wrench):
        raise ZeroDivisionError("inside")

    monkeypatch.setattr(type(alloc), "_allocate", lambda self, w: broken(w))
    if alloc._hot is not None:  # allocate()'s compiled call fails too: the general path
        alloc._hot = lambda w, out: broken(w)
    result = alloc.allocate([0.0, 0.0, 0.0, 0.01, 0.0, 0.0])
    assert result.status is ta.Status.FAILED
    np.testing.assert_array_equal(result.thrusts, paper16.f_min)
    assert "ZeroDivisionError: inside" in result.message

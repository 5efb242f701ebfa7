"""The compiled dual simplex backend against HiGHS (highspy) and scipy's linprog."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import random_layout
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.solvers import LP, SolverStatus, get_backend
from thrustalloc.solvers.dualsimplex_ import elastic_chain

REL = 1e-9


def same_objective(a: float, b: float, scale: float = 1.0) -> bool:
    return abs(a - b) <= REL * max(abs(b), scale)


def allocator_shapes(rng: np.random.Generator, n: int):
    """The lp allocator's three problems for a random 6 x n matrix (scaled units)."""
    M = rng.normal(size=(6, n)) / np.sqrt(n)
    cost = rng.uniform(0.5, 1.5, n)
    lb, ub = np.zeros(n), np.ones(n)
    A_err = np.hstack([M, -np.eye(6), np.eye(6)])
    lb2 = np.concatenate([lb, np.zeros(12)])
    ub2 = np.concatenate([ub, np.full(12, np.inf)])
    err = np.concatenate([np.zeros(n), np.ones(12)])
    exact = LP(cost, A_eq=M, b_eq=np.zeros(6), lb=lb, ub=ub)
    nearest = LP(err, A_eq=A_err, b_eq=np.zeros(6), lb=lb2, ub=ub2)
    at_error = LP(
        np.concatenate([cost, np.zeros(12)]),
        A_eq=A_err,
        b_eq=np.zeros(6),
        A_ub=err[None, :],
        b_ub=[0.0],
        lb=lb2,
        ub=ub2,
    )
    return M, exact, nearest, at_error


def scipy_ref(problem: LP, b_eq, b_ub=None, lb=None, ub=None):
    lb = problem.lb if lb is None else lb
    ub = problem.ub if ub is None else ub
    bounds = [
        (lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
        for lo, hi in zip(lb, ub)
    ]
    return linprog(
        problem.c,
        A_eq=problem.A_eq,
        b_eq=b_eq,
        A_ub=problem.A_ub,
        b_ub=b_ub,
        bounds=bounds,
        method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )


@pytest.mark.parametrize("seed", range(3))
def test_allocator_shaped_lps_match_highs_and_linprog(seed):
    """Thousands of solves of the three LP shapes, warm-started call after call."""
    rng = np.random.default_rng(seed)
    n = (16, 28, 40)[seed]
    M, exact, nearest, at_error = allocator_shapes(rng, n)
    simplex = get_backend("simplex")
    highs = get_backend("highs")
    s0, s1, s2 = (simplex.prepare(p) for p in (exact, nearest, at_error))
    h0, h1, h2 = (highs.prepare(p) for p in (exact, nearest, at_error))
    infeasible = 0
    for k in range(400):
        scale = (0.5, 1.0, 3.0)[k % 3]
        b = M @ rng.uniform(0, scale, n)
        a, h = s0.solve(b_eq=b), h0.solve(b_eq=b)
        assert a.status is h.status
        if a.status is SolverStatus.OPTIMAL:
            assert same_objective(a.objective, h.objective)
            assert np.all(a.x >= -1e-10) and np.all(a.x <= 1 + 1e-10)
            np.testing.assert_allclose(M @ a.x, b, atol=1e-9)
            continue
        infeasible += 1
        assert a.status is SolverStatus.INFEASIBLE
        ref = scipy_ref(exact, b)
        assert ref.status == 2  # scipy agrees there is no exact answer
        e1, f1 = s1.solve(b_eq=b), h1.solve(b_eq=b)
        assert e1.status is f1.status is SolverStatus.OPTIMAL
        assert same_objective(e1.objective, f1.objective)
        bound = [e1.objective * (1 + 1e-9) + 1e-9]
        e2, f2 = s2.solve(b_eq=b, b_ub=bound), h2.solve(b_eq=b, b_ub=bound)
        assert e2.status is f2.status is SolverStatus.OPTIMAL
        assert same_objective(e2.objective, f2.objective)
        if k % 10 == 0:
            ref = scipy_ref(at_error, b, bound)
            assert same_objective(e2.objective, ref.fun, 1e-6)
    assert infeasible > 30
    assert s0.fallbacks == s1.fallbacks == s2.fallbacks == 0


@pytest.mark.parametrize("seed", range(2))
def test_bound_and_cost_changes_match_highs(seed):
    """solve(lb=, ub=, c=) updates the buffers; the warm basis stays usable."""
    rng = np.random.default_rng(10 + seed)
    n = 24
    M, exact, _, _ = allocator_shapes(rng, n)
    s0 = get_backend("simplex").prepare(exact)
    h0 = get_backend("highs").prepare(exact)
    statuses = set()
    for k in range(300):
        lo = rng.uniform(0, 0.3, n) * (rng.random(n) < 0.5)
        hi = lo + rng.uniform(0.05, 1.0, n)
        fixed = rng.random(n) < 0.05
        hi[fixed] = lo[fixed]  # some variables fixed (lb == ub)
        b = M @ rng.uniform(0, 0.8, n)
        kw = {"b_eq": b, "lb": lo, "ub": hi}
        if k % 7 == 0:
            kw["c"] = rng.uniform(-0.5, 1.5, n)
        a, h = s0.solve(**kw), h0.solve(**kw)
        statuses.add(a.status)
        assert a.status is h.status
        if a.status is SolverStatus.OPTIMAL:
            assert same_objective(a.objective, h.objective)
            assert np.all(a.x >= lo - 1e-10) and np.all(a.x <= hi + 1e-10)
    assert statuses == {SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE}
    assert s0.fallbacks == 0


def test_general_lps_with_inequalities_and_one_sided_bounds_match_linprog():
    rng = np.random.default_rng(5)
    simplex = get_backend("simplex")
    checked = {SolverStatus.OPTIMAL: 0, SolverStatus.INFEASIBLE: 0}
    for k in range(150):
        n, m_eq, m_ub = int(rng.integers(3, 12)), int(rng.integers(1, 4)), int(rng.integers(0, 4))
        A_eq = rng.normal(size=(m_eq, n))
        A_ub = rng.normal(size=(m_ub, n)) if m_ub else None
        lb = rng.uniform(-1, 0, n)
        ub = lb + rng.uniform(0.1, 2, n)
        ub[rng.random(n) < 0.3] = np.inf  # one-sided: lb <= x
        down = rng.random(n) < 0.2
        lb[down] = -np.inf  # one-sided: x <= ub (where ub is finite)
        ub[down & ~np.isfinite(ub)] = 1.0
        c = rng.uniform(0.1, 2, n)  # positive cost: bounded below where ub = inf
        c[down] = -rng.uniform(0.1, 2, down.sum())  # ... and where lb = -inf
        x0 = np.where(np.isfinite(lb), lb, ub - 1) + rng.uniform(0, 0.1 if k % 2 else 3, n)
        b_eq = A_eq @ x0
        b_ub = None if A_ub is None else A_ub @ x0 + rng.uniform(-0.5, 0.5, m_ub)
        prob = LP(c, A_eq=A_eq, b_eq=b_eq, A_ub=A_ub, b_ub=b_ub, lb=lb, ub=ub)
        sol = simplex.prepare(prob).solve()
        ref = scipy_ref(prob, b_eq, b_ub)
        if ref.status == 2:
            assert sol.status is SolverStatus.INFEASIBLE
        elif ref.status == 0:
            assert sol.status is SolverStatus.OPTIMAL
            assert same_objective(sol.objective, ref.fun)
        else:
            continue
        checked[sol.status] += 1
    assert min(checked.values()) > 10


def test_what_the_kernel_cannot_take_goes_to_the_fallback():
    simplex = get_backend("simplex")
    # a free variable
    free = LP([1.0, 0.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0.0, -np.inf], ub=[2.0, np.inf])
    p = simplex.prepare(free)
    assert not p.kernel
    sol = p.solve(b_eq=[1.5])
    assert sol.status is SolverStatus.OPTIMAL and "highs" in sol.raw_status
    # rank-deficient rows
    dup = LP([1.0, 2.0], A_eq=[[1.0, 1.0], [2.0, 2.0]], b_eq=[1.0, 2.0], lb=[0, 0], ub=[1, 1])
    p = simplex.prepare(dup)
    assert not p.kernel
    assert p.solve().objective == pytest.approx(1.0)
    # an iteration cap too small for the kernel: the fallback answers, exactly
    rng = np.random.default_rng(3)
    M, exact, _, _ = allocator_shapes(rng, 20)
    p = simplex.prepare(exact, max_iter=1)
    h = get_backend("highs").prepare(exact)
    for _ in range(20):
        b = M @ rng.uniform(0, 0.9, 20)
        a, r = p.solve(b_eq=b), h.solve(b_eq=b)
        assert a.status is r.status
        if r.status is SolverStatus.OPTIMAL:
            assert same_objective(a.objective, r.objective)
    assert p.fallbacks > 0


def test_degenerate_problems_end_on_an_optimum():
    """Equal costs, duplicated columns and a zero demand (many optimal bases)."""
    rng = np.random.default_rng(8)
    M = rng.normal(size=(6, 8))
    M = np.hstack([M, M, -M])  # duplicated and opposed columns
    n = M.shape[1]
    prob = LP(np.ones(n), A_eq=M, b_eq=np.zeros(6), lb=np.zeros(n), ub=np.ones(n))
    p = get_backend("simplex").prepare(prob)
    for k in range(200):
        b = np.zeros(6) if k % 5 == 0 else M @ (rng.uniform(0, 1, n) * (rng.random(n) < 0.3))
        sol = p.solve(b_eq=b)
        ref = scipy_ref(prob, b)
        assert ref.status == 0 and sol.status is SolverStatus.OPTIMAL
        assert same_objective(sol.objective, ref.fun, 1e-3)
    assert p.fallbacks == 0


def test_elastic_chain_needs_kernel_problems():
    rng = np.random.default_rng(0)
    _, exact, nearest, at_error = allocator_shapes(rng, 12)
    highs = [get_backend("highs").prepare(p) for p in (exact, nearest, at_error)]
    assert elastic_chain(*highs, np.ones(6), np.ones(12), 1e-9, 1e-9) is None
    simplex = [get_backend("simplex").prepare(p) for p in (exact, nearest, at_error)]
    chain = elastic_chain(*simplex, np.ones(6), np.ones(12), 1e-9, 1e-9)
    assert chain is not None
    # the shapes must be the elastic ones
    assert elastic_chain(simplex[1], simplex[0], simplex[2], np.ones(6), np.ones(12), 0, 0) is None


@pytest.mark.parametrize("n", [8, 12, 20, 32, 48, 64])
def test_lp_allocator_on_random_layouts_matches_highs(n):
    """The default lp allocator (one compiled call per demand) against HiGHS."""
    rng = np.random.default_rng(n)
    cfg = random_layout(rng, n, f_max=0.5)
    fast = ta.allocator("lp", cfg)
    assert fast.backend == "simplex"
    ref = ta.allocator("lp", cfg, backend="highs")
    statuses = set()
    for k in range(150 if n <= 32 else 60):
        f = rng.uniform(0, 0.6, n) * cfg.f_max
        w = cfg.D @ f * (4.0 if k % 4 == 0 else 1.0)
        a, b = fast.allocate(w), ref.allocate(w)
        statuses.add(a.status)
        assert a.status is b.status, (a.message, b.message)
        assert same_objective(a.fuel, b.fuel, 1e-3 * cfg.f_max.max())
        assert np.all(a.thrusts >= cfg.f_min - 1e-9 * cfg.f_max)
        assert np.all(a.thrusts <= cfg.f_max * (1 + 1e-9))
        if a.status is ta.Status.OPTIMAL:
            np.testing.assert_allclose(a.achieved, w, atol=1e-8 * cfg.f_max.max())
    assert ta.Status.OPTIMAL in statuses


def test_import_thrustalloc_compiles_nothing():
    code = (
        "import sys, thrustalloc as ta\n"
        "a = ta.allocator('pinv', ta.load_config('paper16'))\n"
        "print([m for m in ('numba', 'llvmlite') if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("seed", [11, 12])
def test_lp_fuel_matches_highs_in_and_out_of_reach_whatever_the_history(paper16, seed):
    """Warm-started from whatever came before: fuel equal to HiGHS, every status equal."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, 0.6, (300, paper16.n)) * paper16.f_max
    W = u @ paper16.D.T
    W[rng.random(300) < 0.5] *= 6.0
    W[::37] *= 1e6
    fast = ta.allocator("lp", paper16)
    ref = ta.allocator("lp", paper16, backend="highs")
    for w in W:
        a, b = fast.allocate(w), ref.allocate(w)
        assert a.status is b.status
        assert a.backend == "simplex", a.fallback_reason
        assert same_objective(a.fuel, b.fuel, 1e-6)


def test_compiled_met_test_is_the_verdicts(paper16):
    """The lp hot path's compiled acceptance test is Verdict.met at its tight residual."""
    from thrustalloc.allocators.lp import TIGHT_RESIDUAL
    from thrustalloc.solvers import _simplex_kernel as kernel

    alloc = ta.allocator("lp", paper16)
    verdict, check = alloc._verdict, alloc._chain0._check
    rng = np.random.default_rng(0)
    met = 0
    for k in range(3000):
        f = rng.uniform(-0.005, 0.045, 16) if k % 2 else rng.uniform(0, 0.04, 16)
        w = paper16.D @ f
        if k % 3 == 0:
            w = w + rng.normal(0, 1e-9, 6)
        if k % 7 == 0:
            w = w + rng.normal(0, 1e-6, 6)
        if k % 11 == 0:
            f[k % 16] = np.nan
        with np.errstate(invalid="ignore"):
            tight = np.abs(paper16.D @ f - w).max() <= verdict.tol * TIGHT_RESIDUAL
        expected = verdict.met(f, w) and bool(tight)
        assert bool(kernel.meets(f, w, check)) == expected, k
        met += expected
    assert 300 < met < 2700

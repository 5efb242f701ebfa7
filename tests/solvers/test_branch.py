"""Branch and bound over semi-continuous variables, against brute force over every pattern.

The compiled search (``simplex`` backend, with and without the minimum-value rows), the
Python search on HiGHS' LP, and enumeration of every on/off pattern (each an LP solved by
scipy's HiGHS) must agree on the least cost; the time and node limits give ``failed``.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from scipy.optimize import linprog

from thrustalloc.solvers import LP, SolverStatus
from thrustalloc.solvers.branch import SemiContinuous
from thrustalloc.solvers.highs_milp_ import MILP

RTOL = 1e-9


def brute(c, A, b, lb, ub, least, cap=None) -> float:
    """Least ``c x`` over every pattern: off at 0, on within ``[max(lb, least), ub]``."""
    n = c.size
    best = np.inf
    for on in itertools.product([False, True], repeat=n):
        on = np.array(on)
        if (lb > 0)[~on].any() or (cap is not None and on.sum() > cap):
            continue
        lo = np.where(on, np.maximum(lb, least), 0.0)
        hi = np.where(on, ub, 0.0)
        if (lo > hi).any():
            continue
        r = linprog(c, A_eq=A, b_eq=b, bounds=list(zip(lo, hi, strict=True)), method="highs")
        if r.status == 0:
            best = min(best, r.fun)
    return best


def problem(seed: int, n: int = 7, m: int = 3):
    """A random problem whose demand comes from a point with small (sub-threshold) values."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    c = rng.uniform(0.5, 2.0, n)
    x = rng.uniform(0, 0.5, n) * (rng.uniform(size=n) < 0.6)
    lb, ub = np.zeros(n), np.ones(n)
    least = np.full(n, 0.3)
    if seed % 4 == 3:
        lb[0] = 0.4  # forced on
    return c, A, A @ x, lb, ub, least


def searches(c, A):
    lp = LP(c, A_eq=A, b_eq=np.zeros(A.shape[0]), lb=np.zeros(c.size), ub=np.ones(c.size))
    return {
        "compiled": SemiContinuous.prepare(lp, "simplex"),
        "compiled, no rows": SemiContinuous.prepare(lp, "simplex", cuts=False),
        "python on highs": SemiContinuous.prepare(lp, "highs"),
    }


@pytest.mark.parametrize("seed", range(12))
def test_least_cost_is_that_of_every_pattern(seed):
    c, A, b, lb, ub, least = problem(seed)
    cap = 3 if seed % 3 == 2 else None
    best = brute(c, A, b, lb, ub, least, cap)
    for name, sc in searches(c, A).items():
        r = sc.solve(b, lb, ub, least, cap)
        if not np.isfinite(best):
            assert r.status is SolverStatus.INFEASIBLE, name
            continue
        assert r.status is SolverStatus.OPTIMAL, name
        x = r.x
        on = x > 1e-9
        assert np.all(x[on] >= np.maximum(lb, least)[on] - 1e-9) and np.all(x <= ub + 1e-9)
        assert cap is None or on.sum() <= cap
        np.testing.assert_allclose(A @ x, b, atol=1e-9)
        assert abs(r.objective - best) <= RTOL * abs(best) + 1e-12, (name, r.objective, best)
        assert r.bound <= r.objective and (r.objective - r.bound) <= RTOL * abs(r.objective)


def test_the_rows_cut_nodes_and_keep_the_answer():
    """Small demand components: the minimum-value rows shrink the tree, not the optimum."""
    c, A, _, lb, ub, least = problem(5, n=8)
    rng = np.random.default_rng(1)
    s = searches(c, A)
    nodes = {"compiled": 0, "compiled, no rows": 0}
    for _ in range(20):
        b = A @ (rng.uniform(0, 0.35, c.size) * (rng.uniform(size=c.size) < 0.5))
        got = {k: s[k].solve(b, lb, ub, least) for k in nodes}
        with_rows, without = got["compiled"], got["compiled, no rows"]
        assert with_rows.status is without.status
        if with_rows.status is SolverStatus.OPTIMAL:
            assert with_rows.objective == pytest.approx(without.objective, rel=1e-9)
        for k in nodes:
            nodes[k] += got[k].nodes
    assert nodes["compiled"] < nodes["compiled, no rows"]


def test_guesses_start_the_search_and_limits_give_failed():
    c, A, b, lb, ub, least = problem(2, n=8)
    sc = searches(c, A)["compiled"]
    r = sc.solve(b, lb, ub, least)
    assert r.status is SolverStatus.OPTIMAL
    again = sc.solve(b, lb, ub, least, guesses=(r.x > 1e-9,))
    assert again.objective == pytest.approx(r.objective, rel=1e-12)
    # with a budget of one LP, the guess alone: its point is the incumbent, unproved
    guessed = sc.solve(b, lb, ub, least, max_nodes=1, guesses=(r.x > 1e-9,))
    assert guessed.status is SolverStatus.FAILED and guessed.nodes == 1
    np.testing.assert_allclose(guessed.x, r.x, atol=1e-12)
    late = sc.solve(b, lb, ub, least, deadline=time.perf_counter() - 1.0)
    assert late.status is SolverStatus.FAILED and late.nodes == 0 and late.x is None
    short = sc.solve(b, lb, ub, least, max_nodes=1)
    if r.nodes > 1:
        assert short.status is SolverStatus.FAILED and short.bound <= r.objective + 1e-12
    # the problem's bounds are as given after a search
    np.testing.assert_array_equal(sc.lp.lb, lb)
    np.testing.assert_array_equal(sc.lp.ub, ub)


def test_prepare_refuses_inequality_rows():
    lp = LP([1.0, 1.0], A_ub=[[1.0, 1.0]], b_ub=[1.0], lb=[0, 0], ub=[1, 1])
    with pytest.raises(ValueError, match="equality rows and bounds only"):
        SemiContinuous.prepare(lp)


def test_highs_time_limit_counts_from_each_run():
    """After runs that used more time than the limit, a run still gets its own limit."""
    rng = np.random.default_rng(0)
    n = 60  # a multi-dimensional knapsack HiGHS does not close in a second
    A = rng.uniform(0.5, 1.5, (3, n))
    p = MILP(
        -rng.uniform(1, 2, n),
        A,
        np.full(3, -np.inf),
        np.full(3, 10.3),
        np.zeros(n),
        np.ones(n),
        np.ones(n, bool),
    ).prepare()
    first = p.solve(time_limit=0.3)
    assert first.status is SolverStatus.FAILED and first.raw_status == "Time limit reached"
    second = p.solve(time_limit=0.02)
    assert second.raw_status == "Time limit reached"
    assert second.solve_time < 0.25  # the limit plus the earlier run time would be 0.32 s

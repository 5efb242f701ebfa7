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


def test_continuous_columns_and_inequality_rows():
    """The nearest point: least L1 row error with elastic columns, then least cost at it.

    The elastic columns are continuous (``semi`` leaves them out) and the error bound is
    an inequality row; brute force enumerates the patterns of the semi-continuous part.
    """
    rng = np.random.default_rng(4)
    n, m = 6, 3
    A = rng.normal(size=(m, n))
    lb, ub, least = np.zeros(n), np.ones(n), np.full(n, 0.4)
    E = np.hstack([A, -np.eye(m), np.eye(m)])
    zero_c, err = np.zeros(n), np.ones(2 * m)
    lo, hi = np.r_[lb, np.zeros(2 * m)], np.r_[ub, np.full(2 * m, np.inf)]
    nearest = LP(np.r_[zero_c, err], A_eq=E, b_eq=np.zeros(m), lb=lo, ub=hi)
    c = rng.uniform(0.5, 2.0, n)
    fuel = LP(
        np.r_[c, 0 * err],
        A_eq=E,
        b_eq=np.zeros(m),
        A_ub=[np.r_[zero_c, err]],
        b_ub=[1.0],
        lb=lo,
        ub=hi,
    )
    searches = {
        backend: (
            SemiContinuous.prepare(nearest, backend, semi=n),
            SemiContinuous.prepare(fuel, backend, semi=n),
        )
        for backend in ("simplex", "highs")
    }
    assert searches["simplex"][0].cut_rows == 0 and searches["simplex"][1].cut_rows == 0
    for _ in range(6):
        b = A @ (rng.uniform(0, 0.3, n) * (rng.uniform(size=n) < 0.5)) * 4  # often too far
        best_e = brute_elastic(np.zeros(n), A, b, least, None)
        bound = best_e * (1 + 1e-9) + 1e-12
        best_c = brute_elastic(c, A, b, least, bound)
        for near, cheap in searches.values():
            r = near.solve(b, lb, ub, least)
            assert r.status is SolverStatus.OPTIMAL and r.x.shape == (n,)
            assert r.objective == pytest.approx(best_e, rel=1e-9, abs=1e-12)
            f = cheap.solve(b, lb, ub, least, b_ub=np.array([bound]))
            assert f.status is SolverStatus.OPTIMAL
            assert f.objective == pytest.approx(best_c, rel=1e-9, abs=1e-12)
            assert np.abs(A @ f.x - b).sum() <= bound + 1e-10


def brute_elastic(c, A, b, least, bound) -> float:
    """Least ``c x`` (least L1 error ``|A x - b|`` when ``bound`` is None) over patterns."""
    n, m = c.size, A.shape[0]
    E = np.hstack([A, -np.eye(m), np.eye(m)])
    best = np.inf
    for on in itertools.product([False, True], repeat=n):
        on = np.array(on)
        bounds = [(s, 1.0) if o else (0.0, 0.0) for o, s in zip(on, least, strict=True)]
        bounds += [(0.0, None)] * (2 * m)
        if bound is None:
            cost = np.r_[np.zeros(n), np.ones(2 * m)]
            r = linprog(cost, A_eq=E, b_eq=b, bounds=bounds, method="highs")
        else:
            row = np.r_[np.zeros(n), np.ones(2 * m)][None, :]
            r = linprog(
                np.r_[c, np.zeros(2 * m)],
                A_eq=E,
                b_eq=b,
                A_ub=row,
                b_ub=[bound],
                bounds=bounds,
                method="highs",
            )
        if r.status == 0:
            best = min(best, r.fun)
    return best


def test_highs_time_limit_counts_from_each_run():
    """After runs that used more time than the limit, a run still gets its own limit."""
    rng = np.random.default_rng(0)
    # a multi-dimensional knapsack HiGHS does not close in seconds on any machine (still
    # a 3% gap after 15 s on one core; 60 items and 3 rows close in 0.3 s on a fast one)
    n, m = 200, 8
    A = rng.uniform(0.5, 1.5, (m, n))
    p = MILP(
        -rng.uniform(1, 2, n),
        A,
        np.full(m, -np.inf),
        np.full(m, n / 6 + 0.3),
        np.zeros(n),
        np.ones(n),
        np.ones(n, bool),
    ).prepare()
    first = p.solve(time_limit=0.3)
    assert first.status is SolverStatus.FAILED and first.raw_status == "Time limit reached"
    second = p.solve(time_limit=0.02)
    assert second.raw_status == "Time limit reached"
    assert second.solve_time < 0.25  # the limit plus the earlier run time would be 0.32 s

"""The explicit LP backend (precomputed optimal bases) against scipy's HiGHS."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from thrustalloc.solvers import LP, SolverStatus, get_backend


def random_lp(seed: int, n: int = 14, m: int = 6, degenerate: bool = False):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    A = np.hstack([A, -A[:, : n // 2]])  # opposed columns: bounded, positively spanning
    n = A.shape[1]
    c = np.ones(n) if degenerate else rng.uniform(0.5, 2.0, n)
    lb = np.zeros(n) if degenerate else rng.uniform(0.0, 0.2, n)
    ub = lb + rng.uniform(0.5, 1.5, n)
    return A, c, lb, ub, rng


@pytest.mark.parametrize("degenerate", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_explicit_matches_highs_on_random_right_hand_sides(seed, degenerate):
    A, c, lb, ub, rng = random_lp(seed, degenerate=degenerate)
    problem = LP(c, A_eq=A, b_eq=np.zeros(6), lb=lb, ub=ub)
    prepared = get_backend("explicit").prepare(problem, max_bases=60_000)  # 54,264 bases
    fast = 0
    for scale in [0.1] * 40 + [0.9] * 40 + [3.0] * 20:  # interior, near the bounds, outside
        x0 = lb + scale * rng.uniform(0, 1, len(c)) * (ub - lb)
        b = A @ x0
        sol = prepared.solve(b_eq=b)
        ref = linprog(c, A_eq=A, b_eq=b, bounds=list(zip(lb, ub)), method="highs")
        if ref.status == 2:
            assert sol.status is SolverStatus.INFEASIBLE
            continue
        assert ref.status == 0
        assert sol.status is SolverStatus.OPTIMAL
        assert sol.objective == pytest.approx(ref.fun, rel=1e-9, abs=1e-12)
        assert np.all(sol.x >= lb - 1e-12) and np.all(sol.x <= ub + 1e-12)
        np.testing.assert_allclose(A @ sol.x, b, atol=1e-10)
        fast += sol.iterations == 0
    assert fast >= 40  # the interior demands are answered from the tables


def test_explicit_stays_exact_after_a_cost_change_and_with_inequalities():
    A, c, lb, ub, _ = random_lp(7)
    problem = LP(c, A_eq=A, b_eq=np.zeros(6), lb=lb, ub=ub)
    prepared = get_backend("explicit").prepare(problem, max_bases=60_000)  # 54,264 bases
    b = A @ (lb + 0.3 * (ub - lb))
    c2 = c[::-1].copy()
    sol = prepared.solve(c=c2, b_eq=b)
    ref = linprog(c2, A_eq=A, b_eq=b, bounds=list(zip(lb, ub)), method="highs")
    assert sol.objective == pytest.approx(ref.fun, rel=1e-9)
    row = np.ones((1, len(c)))
    with_ub = get_backend("explicit").prepare(
        LP(c, A_eq=A, b_eq=b, A_ub=row, b_ub=[ub.sum()], lb=lb, ub=ub)
    )
    ref = linprog(
        c, A_ub=row, b_ub=[ub.sum()], A_eq=A, b_eq=b, bounds=list(zip(lb, ub)), method="highs"
    )
    assert with_ub.solve().objective == pytest.approx(ref.fun, rel=1e-9)

"""The KKT polish (``thrustalloc.solvers.polish``): exact answers, checked certificates.

References are independent: scipy's bounded least squares (``lsq_linear``, BVLS) on
box QPs, and a brute force over every choice of active bounds on small QPs with rows.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import qp_reference
from scipy.optimize import lsq_linear

from thrustalloc.solvers import QP, SolverStatus, available_backends, get_backend
from thrustalloc.solvers.certified import polish_for, polished
from thrustalloc.solvers.polish import POLISH_TOL, KktPolish

POLISHED = [b for b in ("highs", "clarabel", "osqp") if b in available_backends("qp")]


def ill_conditioned(rng, n: int, rank: int = 6, eps: float = 1e-6):
    """``P = 2 (M'M + eps I)`` with ``M`` of rank 6, the shape of the qp allocator's."""
    M = rng.standard_normal((rank, n)) / np.sqrt(n)
    P = 2.0 * (M.T @ M + eps * np.eye(n))
    return 0.5 * (P + P.T), M


def lsq_reference(P, q, lb, ub):
    """The box-QP minimiser as bounded least squares: ``A'A = P``, ``A'b = -q``."""
    A = np.linalg.cholesky(P).T
    b = np.linalg.solve(A.T, -q)
    return lsq_linear(A, b, bounds=(lb, ub), method="bvls", tol=1e-15).x


def brute_force(P, q, lb, ub, A=None, b=None):
    """Try every choice of active bounds; return the one point meeting the KKT conditions."""
    n = len(q)
    m = 0 if A is None else A.shape[0]
    found = []
    for pattern in itertools.product((-1, 0, 1), repeat=n):
        pat = np.array(pattern)
        free = pat == 0
        x = np.where(pat < 0, lb, ub).astype(float)
        rhs = -(q[free] + P[np.ix_(free, ~free)] @ x[~free])
        K = P[np.ix_(free, free)]
        if m:
            K = np.block([[K, A[:, free].T], [A[:, free], np.zeros((m, m))]])
            rhs = np.concatenate([rhs, b - A[:, ~free] @ x[~free]])
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            continue
        x[free] = sol[: free.sum()]
        y = sol[free.sum() :]
        g = P @ x + q + (A.T @ y if m else 0.0)
        ok = np.all(x >= lb - 1e-12) and np.all(x <= ub + 1e-12)
        ok &= np.all(g[pat < 0] >= -1e-12) and np.all(g[pat > 0] <= 1e-12)
        ok &= np.all(np.abs(g[free]) <= 1e-9) and (not m or np.all(np.abs(A @ x - b) <= 1e-9))
        if ok:
            found.append(x)
    assert found
    return found[0]


def test_polish_from_a_poor_guess_is_the_bounded_least_squares_minimiser():
    rng = np.random.default_rng(11)
    for i in range(40):
        n = int(rng.integers(8, 25))
        P, M = ill_conditioned(rng, n)
        q = -2.0 * M.T @ rng.normal(size=6) * 3
        lb, ub = np.zeros(n), np.ones(n)
        ref = lsq_reference(P, q, lb, ub)
        guess = np.clip(ref + rng.normal(scale=0.05, size=n), lb, ub)  # off by 5e-2
        x, bound = KktPolish(P).polish(guess, q, lb, ub)
        assert x is not None, i
        assert bound <= POLISH_TOL
        assert np.max(np.abs(x - ref)) <= 1e-8, i
        assert np.max(np.abs(x - ref)) <= bound + 1e-12  # the certificate holds
        cold, _ = KktPolish(P).polish(lb.copy(), q, lb, ub)  # a guess that knows nothing
        assert cold is not None and np.max(np.abs(cold - ref)) <= 1e-8, i


@pytest.mark.parametrize("m", [0, 2])
def test_polish_matches_a_brute_force_over_active_sets(m):
    rng = np.random.default_rng(12 + m)
    for i in range(40):
        n = 6
        P, M = ill_conditioned(rng, n, rank=3, eps=1e-4)
        q = -2.0 * M.T @ rng.normal(size=3) * 2
        lb, ub = -rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        start = rng.uniform(lb, ub)  # within the bounds, far from the minimiser
        A = rng.standard_normal((m, n)) if m else None
        b = A @ start if m else None  # the start meets the rows, as a backend's answer does
        ref = brute_force(P, q, lb, ub, A, b)
        np.testing.assert_allclose(
            ref, qp_reference(QP(P, q, A_eq=A, b_eq=b, lb=lb, ub=ub)), atol=1e-7
        )
        x, bound = KktPolish(P, A).polish(start, q, lb, ub, b)
        assert x is not None, i
        np.testing.assert_allclose(x, ref, atol=1e-9, rtol=0)
        assert bound <= POLISH_TOL


def test_the_bound_is_never_below_the_true_distance():
    """At any point within the bounds, the certified bound covers the distance to x*."""
    rng = np.random.default_rng(13)
    P, M = ill_conditioned(rng, 12, eps=1e-3)
    q = -2.0 * M.T @ rng.normal(size=6) * 3
    lb, ub = np.zeros(12), np.ones(12)
    ref = lsq_reference(P, q, lb, ub)
    polish = KktPolish(P)
    for scale in (1e-9, 1e-6, 1e-3, 1e-1):
        for _ in range(20):
            x = np.clip(ref + rng.normal(scale=scale, size=12), lb, ub)
            assert polish.certify(x, np.zeros(0), q, lb, ub) >= np.linalg.norm(x - ref)
    assert polish.certify(ref + 2.0, np.zeros(0), q, lb, ub) == np.inf  # outside the box


def test_nothing_is_certified_without_strong_convexity_or_with_inequality_rows():
    P = np.diag([1.0, 0.0])
    assert KktPolish(P).mu == 0
    assert KktPolish(P).polish(np.zeros(2), np.zeros(2), -np.ones(2), np.ones(2)) == (
        None,
        np.inf,
    )
    assert polish_for(QP(P, [0.0, 0.0])) is None
    # singular P, but positive definite on the rows' null space: certified
    assert polish_for(QP(P, [0.0, 0.0], A_eq=[[0.0, 1.0]], b_eq=[0.5])) is not None
    assert polish_for(QP(np.eye(2), [0.0, 0.0], A_ub=[[1.0, 1.0]], b_ub=[1.0])) is None


def test_a_failed_certificate_keeps_the_backend_answer_and_says_so():
    rng = np.random.default_rng(14)
    P, M = ill_conditioned(rng, 16)
    qp = QP(P, -2.0 * M.T @ rng.normal(size=6), lb=np.zeros(16), ub=np.ones(16))
    prepared = get_backend("daqp").prepare(qp)
    x0 = prepared.solve().x + 1e-3  # a point off the minimiser
    strict = KktPolish(P, tol=0.0)  # nothing passes
    x, status, raw = polished(prepared, strict, x0, SolverStatus.OPTIMAL, "solved")
    assert x is x0 and status is SolverStatus.OPTIMAL
    assert raw == "solved; approximate: KKT certificate failed"
    assert np.isnan(prepared.error_bound)
    x, status, raw = polished(prepared, KktPolish(P), x0, SolverStatus.FAILED, "max iter")
    assert status is SolverStatus.OPTIMAL and "polished" in raw
    assert prepared.error_bound <= POLISH_TOL
    np.testing.assert_allclose(x, qp_reference(qp), atol=1e-8, rtol=0)


@pytest.mark.parametrize("name", POLISHED)
def test_backends_answer_certified_and_exact_on_ill_conditioned_qps(name):
    rng = np.random.default_rng(15)
    for i in range(10):
        P, M = ill_conditioned(rng, 16)
        kw = {"A_eq": rng.standard_normal((2, 16))} if i % 2 else {}
        if kw:
            kw["b_eq"] = kw["A_eq"] @ rng.uniform(0, 1, 16)
        qp = QP(P, -2.0 * M.T @ rng.normal(size=6) * 3, lb=np.zeros(16), ub=np.ones(16), **kw)
        sol = get_backend(name).prepare(qp).solve()
        assert sol.status is SolverStatus.OPTIMAL and "polished" in sol.raw_status, i
        assert sol.error_bound <= POLISH_TOL
        assert np.max(np.abs(sol.x - qp_reference(qp))) <= 1e-7, i
        own = get_backend(name).prepare(qp, kkt_polish=False).solve()
        assert np.isnan(own.error_bound) and "polished" not in own.raw_status


def test_an_exact_backend_carries_no_certificate():
    qp = QP(np.eye(2), [-2.0, 0.5], lb=[0, 0], ub=[1, 1])
    assert np.isnan(get_backend("daqp").prepare(qp).solve().error_bound)


@pytest.mark.parametrize(
    "name, stop", [("highs", {"qp_iteration_limit": 2}), ("osqp", {"max_iter": 25})]
)
def test_a_solve_stopped_early_is_optimal_only_when_certified(name, stop):
    if name not in POLISHED:
        pytest.skip(f"{name} is not installed")
    rng = np.random.default_rng(16)
    P, M = ill_conditioned(rng, 16)
    qp = QP(P, -2.0 * M.T @ rng.normal(size=6) * 3, lb=np.zeros(16), ub=np.ones(16))
    own = get_backend(name).prepare(qp, kkt_polish=False, **stop).solve()
    assert own.status is SolverStatus.FAILED  # the solver stopped short of its tolerances
    sol = get_backend(name).prepare(qp, **stop).solve()
    assert sol.status is SolverStatus.OPTIMAL and "polished" in sol.raw_status
    assert sol.error_bound <= POLISH_TOL
    np.testing.assert_allclose(sol.x, qp_reference(qp), atol=1e-7, rtol=0)

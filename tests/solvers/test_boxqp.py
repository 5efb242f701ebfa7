"""The ``boxqp`` backend: a compiled warm-started primal active-set box-QP solver.

Cross-checked against DAQP, scipy's bounded least squares (``lsq_linear``, BVLS) and
brute force over the active sets on small problems; warm and cold starts; fixed
variables; bad input; the iteration bound (unproven answers go to the fallback); and
the ``qp`` allocator on it (random layouts of 8 to 64 thrusters, out-of-reach and
huge demands, per-cycle limits with stuck and failed thrusters).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_layout
from scipy.optimize import lsq_linear

import thrustalloc as ta
from thrustalloc.solvers import QP, SolverStatus, get_backend


def _random_qp(
    rng: np.random.Generator, n: int, eps: float = 1e-6
) -> tuple[QP, tuple[np.ndarray, np.ndarray]]:
    """``|A x - b|^2 + eps |x|^2`` (A of rank 6: qp's shape) as a QP, and as least squares."""
    A = rng.normal(size=(6, n))
    b = rng.normal(size=6) * rng.uniform(0.1, 5.0)
    P = 2.0 * (A.T @ A + eps * np.eye(n))
    lb = np.zeros(n)
    ub = rng.uniform(0.5, 2.0, n)
    ls = (np.vstack([A, np.sqrt(eps) * np.eye(n)]), np.concatenate([b, np.zeros(n)]))
    return QP(P, -2.0 * A.T @ b, lb=lb, ub=ub), ls


def _brute_force(qp: QP) -> np.ndarray:
    """The minimiser over every assignment free / at lower / at upper (small n)."""
    n = qp.n
    P, q = np.array(qp.P), np.array(qp.q)
    best, best_x = np.inf, None
    for states in itertools.product((0, 1, 2), repeat=n):
        x = np.where(np.array(states) == 1, qp.lb, np.where(np.array(states) == 2, qp.ub, 0.0))
        free = np.array(states) == 0
        if free.any():
            rhs = -(q[free] + P[free][:, ~free] @ x[~free])
            x[free] = np.linalg.solve(P[np.ix_(free, free)], rhs)
        if np.all(x >= qp.lb - 1e-12) and np.all(x <= qp.ub + 1e-12):
            f = 0.5 * x @ P @ x + q @ x
            if f < best:
                best, best_x = f, x
    return best_x


def test_small_problems_agree_with_brute_force_and_bvls():
    rng = np.random.default_rng(1)
    for _ in range(30):
        qp, (A_ls, b_ls) = _random_qp(rng, 5, eps=1e-3)
        x = get_backend("boxqp").prepare(qp).solve()
        assert x.status is SolverStatus.OPTIMAL
        np.testing.assert_allclose(x.x, _brute_force(qp), atol=1e-9)
        ref = lsq_linear(A_ls, b_ls, bounds=(qp.lb, qp.ub), method="bvls", tol=1e-14)
        np.testing.assert_allclose(x.x, ref.x, atol=1e-9)


@pytest.mark.parametrize("n", [8, 16, 28, 64])
def test_random_problems_agree_with_daqp_warm_and_cold(n):
    rng = np.random.default_rng(n)
    qp, _ = _random_qp(rng, n)
    warm = get_backend("boxqp").prepare(qp)
    daqp = get_backend("daqp").prepare(qp, primal_tol=1e-11)
    for _ in range(40):
        q = rng.normal(size=n) * rng.uniform(0.1, 10)
        a = warm.solve(q=q)
        cold = get_backend("boxqp").prepare(QP(qp.P, q, lb=qp.lb, ub=qp.ub)).solve()
        ref = daqp.solve(q=q)
        assert a.status is SolverStatus.OPTIMAL and warm.fallbacks == 0
        np.testing.assert_allclose(a.x, ref.x, atol=1e-9)
        np.testing.assert_array_equal(a.x, cold.x)  # the answer of the final active set
        assert np.all(a.x >= qp.lb) and np.all(a.x <= qp.ub)


def test_fixed_and_infinite_bounds():
    rng = np.random.default_rng(3)
    qp, _ = _random_qp(rng, 10)
    lb, ub = np.array(qp.lb), np.array(qp.ub)
    lb[2] = ub[2] = 0.3  # fixed
    lb[4], ub[4] = -np.inf, np.inf  # free
    ub[5] = np.inf
    problem = QP(qp.P, qp.q, lb=lb, ub=ub)
    x = get_backend("boxqp").prepare(problem).solve()
    ref = get_backend("daqp").prepare(problem, primal_tol=1e-11).solve()
    assert x.status is SolverStatus.OPTIMAL
    assert x.x[2] == 0.3
    np.testing.assert_allclose(x.x, ref.x, atol=1e-9)


def test_bad_input_is_not_an_answer():
    rng = np.random.default_rng(4)
    qp, _ = _random_qp(rng, 6)
    prepared = get_backend("boxqp").prepare(qp)
    assert prepared.solve_x(q=np.full(6, np.nan)) is None
    assert prepared.solve_x(q=np.full(6, np.inf)) is None
    sol = prepared.solve(lb=np.full(6, 2.0), ub=np.ones(6))
    assert sol.status is SolverStatus.INFEASIBLE
    good = prepared.solve(q=qp.q, lb=qp.lb, ub=qp.ub)  # and nothing of it survives
    assert good.status is SolverStatus.OPTIMAL


def test_the_iteration_bound_proves_nothing_and_the_fallback_answers():
    rng = np.random.default_rng(5)
    qp, _ = _random_qp(rng, 20)
    prepared = get_backend("boxqp").prepare(qp, max_iter=1)
    q = rng.normal(size=20) * 5
    assert prepared.solve_x(q=q) is None  # one iteration cannot reach this optimum
    sol = prepared.solve(q=q)
    assert sol.status is SolverStatus.OPTIMAL and prepared.fallbacks == 1
    assert sol.raw_status.endswith("(daqp)")
    ref = get_backend("daqp").prepare(qp, primal_tol=1e-11).solve(q=q)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-9)


def test_problems_with_rows_go_to_the_fallback():
    qp = QP(np.eye(2) * 2, [-2.0, -2.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0, 0], ub=[1, 1])
    prepared = get_backend("boxqp").prepare(qp)
    assert not prepared.kernel
    sol = prepared.solve()
    np.testing.assert_allclose(sol.x, [0.5, 0.5], atol=1e-9)


# ---------------------------------------------------------------- the qp allocator on it
@pytest.mark.parametrize("n", [8, 20, 64])
def test_qp_on_boxqp_agrees_with_daqp_on_random_layouts(n):
    cfg = random_layout(np.random.default_rng(n), n, f_max=0.5)
    box = ta.allocator("qp", cfg, backend="boxqp")
    daqp = ta.allocator("qp", cfg, backend="daqp")
    rng = np.random.default_rng(n + 1)
    W = (cfg.D @ (rng.uniform(0, 0.6, (n, 60)) * cfg.f_max[:, None])).T
    W[::3] *= 6.0  # out of reach
    W[::7] *= 1e6  # huge
    for w in W:
        a, b = box.allocate(w), daqp.allocate(w)
        assert a.status == b.status, (a.message, b.message)
        assert a.status in (ta.Status.OPTIMAL, ta.Status.SATURATED)
        # the regularised problem's conditioning (1e6): DAQP, quadprog and boxqp differ
        # by up to 2e-8 f_max at 64 thrusters, at equal objectives to 1e-13
        np.testing.assert_allclose(a.thrusts, b.thrusts, atol=5e-8 * cfg.f_max.max())
        if a.status is ta.Status.SATURATED and np.abs(w).max() < 1e5:
            assert a.backend == "boxqp"  # certified in the compiled call
            assert a.error_bound == pytest.approx(b.error_bound, rel=1e-9, abs=1e-12)


def test_qp_default_backend_by_layout_size():
    assert ta.allocator("qp", ta.load_config("paper16")).chain[:2] == ("boxqp", "daqp")
    big = random_layout(np.random.default_rng(2), 40, f_max=0.5)
    assert ta.allocator("qp", big).chain[:2] == ("daqp", "boxqp")


def test_qp_per_cycle_limits_stuck_and_failed_thrusters(paper16):
    box = ta.allocator("qp", paper16)
    daqp = ta.allocator("qp", paper16, backend="daqp")
    rng = np.random.default_rng(6)
    for k in range(40):
        f_min, f_max = np.zeros(16), np.array(paper16.f_max) * rng.uniform(0.7, 1.0, 16)
        f_min[k % 16] = f_max[k % 16] = 0.02  # stuck on
        f_max[(k + 5) % 16] = 0.0  # and one failed off
        for alloc in (box, daqp):
            alloc.set_limits(f_min=f_min, f_max=f_max)
        w = paper16.D @ (rng.uniform(0, 0.6, 16) * paper16.f_max) * (4.0 if k % 4 == 0 else 1.0)
        a, b = box.allocate(w), daqp.allocate(w)
        assert a.status == b.status
        assert a.thrusts[k % 16] == 0.02 and a.thrusts[(k + 5) % 16] == 0.0
        np.testing.assert_allclose(a.thrusts, b.thrusts, atol=1e-9 * 0.04)


def test_qp_unproven_kernel_answers_go_through_the_chain(paper16):
    qp = ta.allocator("qp", paper16, solver_settings={"max_iter": 1})
    daqp = ta.allocator("qp", paper16, backend="daqp")
    rng = np.random.default_rng(9)
    for _ in range(30):
        w = paper16.D @ (rng.uniform(0, 0.6, 16) * paper16.f_max)
        a, ref = qp.allocate(w), daqp.allocate(w)
        assert a.status is ref.status is ta.Status.OPTIMAL
        np.testing.assert_allclose(a.thrusts, ref.thrusts, atol=1e-9 * 0.04)
    assert qp._stages[0].problems[0].fallbacks >= 5  # the kernel's own fallback, DAQP


def test_qp_batch_rows_equal_allocate(paper16):
    rng = np.random.default_rng(8)
    W = (paper16.D @ (rng.uniform(0, 0.6, (16, 200)) * paper16.f_max[:, None])).T
    W[::5] *= 6.0
    batch = ta.allocator("qp", paper16).allocate_batch(W)
    one = ta.allocator("qp", paper16)
    for i, w in enumerate(W):
        a = one.allocate(w)
        assert batch.status[i] == a.status.value
        np.testing.assert_array_equal(batch.thrusts[i], a.thrusts)

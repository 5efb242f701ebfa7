"""A ``saturated`` answer carries its own certificate: a bound on the least error and its gap.

Faults injected into the first backend (it answers zeros) must not come back as
``saturated`` with zero thrust; far demands (10x to 1000x the reach, random
directions) must be answered within the stated tolerance of the nearest attainable
error, computed independently (scipy's HiGHS linprog for lp's weighted L1 error,
scipy's bounded-variable least squares for qp's weighted L2 error).
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

import thrustalloc as ta
from thrustalloc.allocators.certificate import SATURATED_RTOL, certify, qp_slack
from thrustalloc.allocators.verdict import Verdict
from thrustalloc.solvers.daqp_ import _DaqpPrepared
from thrustalloc.solvers.dualsimplex_ import ElasticChain


def _weights(alloc: ta.Allocator) -> np.ndarray:
    return np.asarray(alloc._wv)


def _l1_error(cfg: ta.ThrusterConfig, wv: np.ndarray, F: np.ndarray, C: np.ndarray) -> float:
    return float(np.abs(wv * (cfg.D @ F - C)).sum())


def _l2_error(cfg: ta.ThrusterConfig, wv: np.ndarray, F: np.ndarray, C: np.ndarray) -> float:
    return float(np.linalg.norm(wv * (cfg.D @ F - C)))


def _nearest_l1(cfg: ta.ThrusterConfig, wv: np.ndarray, C: np.ndarray) -> float:
    """Least weighted L1 error by linprog: [F, s+, s-], Wv (D F - C) = s+ - s-."""
    n = cfg.n
    A = np.hstack([wv[:, None] * cfg.D, -np.eye(6), np.eye(6)])
    res = linprog(
        np.concatenate([np.zeros(n), np.ones(12)]),
        A_eq=A,
        b_eq=wv * C,
        bounds=[*zip(cfg.f_min, cfg.f_max), *[(0, None)] * 12],
        method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )
    assert res.status == 0, res.message
    # the error its thrusts make: an attainable error, so at least the least one
    return _l1_error(cfg, wv, res.x[:n], C)


def _nearest_l2(cfg: ta.ThrusterConfig, wv: np.ndarray, C: np.ndarray) -> float:
    """Least weighted L2 error by bounded-variable least squares (an exact active set)."""
    res = lsq_linear(
        wv[:, None] * cfg.D, wv * C, bounds=(cfg.f_min, cfg.f_max), method="bvls", tol=1e-14
    )
    return _l2_error(cfg, wv, res.x, C)


def _far_demands(cfg: ta.ThrusterConfig, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    reach = Verdict(cfg, cfg.f_min, cfg.f_max).reach
    u = rng.normal(size=(k, 6))
    u /= np.abs(u).max(axis=1, keepdims=True)
    return u * reach * 10 ** rng.uniform(1, 3, (k, 1))  # 10x to 1000x the reach


# ---------------------------------------------------------------- fault injection
def _zeros_from_the_chain(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled chain answers zeros and its own check says nothing (allocators built after)."""
    call = ElasticChain.call

    def zeros(self: ElasticChain, w: np.ndarray, out: np.ndarray) -> tuple[int, int]:
        _, iterations = call(self, w, out)
        out[:] = 0.0
        return 0, iterations

    monkeypatch.setattr(ElasticChain, "call", zeros)
    # allocate()'s own entry to the call, taken when an allocator is built (after this)
    monkeypatch.setattr(ElasticChain, "hot_call", lambda self: partial(zeros, self))


def test_lp_zeros_from_the_first_backend_give_the_next_backends_certified_answer(
    paper16, monkeypatch
):
    _zeros_from_the_chain(monkeypatch)
    lp = ta.allocator("lp", paper16)
    C = np.array([0, 0, 0, 1.0, 0, 0])
    a = lp.allocate(C)
    assert a.status is ta.Status.SATURATED, a.message
    assert a.backend == "highs", a.fallback_reason
    assert "simplex: not the nearest attainable wrench" in a.fallback_reason
    assert a.fuel > 0.05  # not the zeros: T1 and T2 push 0.08 N along x
    wv = _weights(lp)
    err = _l1_error(paper16, wv, a.thrusts, C)
    assert err == pytest.approx(a.error_bound + a.error_gap, abs=1e-12)
    assert err <= _nearest_l1(paper16, wv, C) + SATURATED_RTOL * (err + 0.04)


def test_lp_zeros_with_no_other_backend_fail_with_f_min(paper16, monkeypatch):
    _zeros_from_the_chain(monkeypatch)
    lp = ta.allocator("lp", paper16, fallbacks=())
    a = lp.allocate([0, 0, 0, 1.0, 0, 0])
    assert a.status is ta.Status.FAILED
    np.testing.assert_array_equal(a.thrusts, paper16.f_min)
    assert "not the nearest attainable wrench" in a.message


def test_qp_zeros_from_daqp_give_the_next_backends_certified_answer(paper16, monkeypatch):
    qp = ta.allocator("qp", paper16)
    monkeypatch.setattr(_DaqpPrepared, "solve_x", lambda self, **kw: np.zeros(self.n))
    C = np.array([0, 0, 0, 1.0, 0, 0])
    a = qp.allocate(C)
    assert a.status is ta.Status.SATURATED, a.message
    assert a.backend == "qpsolvers:quadprog", a.fallback_reason
    assert "daqp: not the nearest attainable wrench" in a.fallback_reason
    assert a.fuel > 0.05
    wv = _weights(qp)
    err = _l2_error(paper16, wv, a.thrusts, C)
    assert err == pytest.approx(a.error_bound + a.error_gap, abs=1e-12)
    assert err <= _nearest_l2(paper16, wv, C) + 1e-6 * 0.04


# ---------------------------------------------------------------- far demands
def test_lp_far_demands_are_within_the_tolerance_of_the_nearest_error(paper16):
    lp = ta.allocator("lp", paper16)
    wv = _weights(lp)
    f_ref = float(paper16.f_max.max())
    worst = 0.0
    for C in _far_demands(paper16, 500, seed=17):
        a = lp.allocate(C)
        assert a.status is ta.Status.SATURATED, a.message
        err = _l1_error(paper16, wv, a.thrusts, C)
        best = _nearest_l1(paper16, wv, C)
        tol = SATURATED_RTOL * (err + f_ref)
        assert err <= best + tol, (C, err, best, a.message)
        # the bound is a true lower bound (to linprog's precision) and the gap is the rest
        assert a.error_bound <= best + 1e-9 * best, (C, a.error_bound, best)
        assert a.error_gap == pytest.approx(err - a.error_bound, abs=1e-9 * err)
        assert a.error_gap <= tol
        worst = max(worst, (err - best) / best)
    assert worst <= SATURATED_RTOL


def test_qp_far_demands_are_within_the_tolerance_of_the_nearest_error(paper16):
    qp = ta.allocator("qp", paper16)
    wv = _weights(qp)
    f_ref = float(paper16.f_max.max())
    lb, ub = paper16.f_min / paper16.f_max, np.ones(paper16.n)
    slack = qp_slack(qp.eps, np.ones(paper16.n), lb, ub, np.zeros(paper16.n)) * f_ref**2
    for C in _far_demands(paper16, 500, seed=18):
        a = qp.allocate(C)
        assert a.status is ta.Status.SATURATED, a.message
        err = _l2_error(paper16, wv, a.thrusts, C)
        best = _nearest_l2(paper16, wv, C)
        assert err <= best + SATURATED_RTOL * (err + f_ref) + slack / err, (C, err, best)
        assert a.error_bound <= best * (1 + 1e-12) + 1e-15, (C, a.error_bound, best)
        assert a.error_gap == pytest.approx(err - a.error_bound, abs=1e-9 * err)


def test_the_compiled_certificate_agrees_with_the_python_one(paper16):
    """lp's kernel bound and gap on its saturated answers, against certify() on them.

    certify() is given the duals HiGHS finds for the nearest-wrench LP (the kernel uses
    its own simplex's): both bound the same least error.
    """
    lp = ta.allocator("lp", paper16)
    wv = _weights(lp)
    v = Verdict(paper16, paper16.f_min, paper16.f_max)
    rng = np.random.default_rng(5)
    W = (paper16.D @ (rng.uniform(0, 1, (paper16.n, 200)) * paper16.f_max[:, None])).T * 3
    checked = 0
    for C in W:
        a = lp.allocate(C)
        if a.status is not ta.Status.SATURATED:
            continue
        assert a.backend == "simplex" and not a.fallback_reason
        bound, _, near = certify(v, a.thrusts, C, wv, False, 0.04, duals=lp._highs_duals(C))
        assert near
        assert a.error_bound == pytest.approx(bound, rel=1e-9, abs=1e-12)
        assert a.error_gap <= SATURATED_RTOL * (a.error_bound + 0.04)
        assert a.error_bound <= _nearest_l1(paper16, wv, C) * (1 + 1e-9)
        checked += 1
    assert checked > 100


def test_optimal_answers_have_no_bound(paper16):
    a = ta.allocator("lp", paper16).allocate([0, 0, 0, 0.01, 0, 0])
    assert a.status is ta.Status.OPTIMAL
    assert np.isnan(a.error_bound) and np.isnan(a.error_gap)

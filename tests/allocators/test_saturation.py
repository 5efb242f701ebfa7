"""Saturation policies of lp and qp against independent formulations (scipy HiGHS, cvxpy)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_layout
from scipy.optimize import linprog

import thrustalloc as ta

POLICIES = ["nearest", "direction", "torque_first"]


def _out_of_reach(rng, config, k=3):
    """Demands 2-4 times a wrench the thrusters make at up to 0.8 f_max: out of reach
    for most random layouts (the verdict decides; the tests skip those in reach)."""
    return [
        config.D @ (rng.uniform(0, 0.8, config.n) * config.f_max) * rng.uniform(2, 4)
        for _ in range(k)
    ]


def _bounds(config):
    return list(zip(config.f_min, config.f_max))


def _scipy_lambda(config, C):
    """max lambda s.t. D F = lambda C, f_min <= F <= f_max, 0 <= lambda <= 1."""
    n = config.n
    res = linprog(
        np.r_[np.zeros(n), -1.0],
        A_eq=np.hstack([config.D, -C[:, None]]),
        b_eq=np.zeros(6),
        bounds=[*_bounds(config), (0, 1)],
        method="highs",
    )
    assert res.status == 0, res.message
    return float(res.x[-1])


def _scipy_fuel_at(config, wrench):
    res = linprog(
        np.ones(config.n), A_eq=config.D, b_eq=wrench, bounds=_bounds(config), method="highs"
    )
    assert res.status == 0, res.message
    return float(res.fun)


def _l1_epigraph(config, C, rows, hold=()):
    """min sum |(D F - C)_rows| (epigraph form) with earlier row errors held.

    ``hold`` is a sequence of (rows, value): sum |(D F - C)_rows| <= value.
    Returns (value, F).
    """
    n = config.n
    groups = [rows, *[r for r, _ in hold]]
    # variables [F, t_g for each group's rows]
    sizes = [len(g) for g in groups]
    m = n + sum(sizes)
    cost = np.zeros(m)
    A_ub, b_ub = [], []
    off = n
    for gi, g in enumerate(groups):
        for k, j in enumerate(g):
            row = np.zeros(m)
            row[:n] = config.D[j]
            row[off + k] = -1.0
            A_ub.append(row)
            b_ub.append(C[j])  # D F - C <= t
            row = np.zeros(m)
            row[:n] = -config.D[j]
            row[off + k] = -1.0
            A_ub.append(row)
            b_ub.append(-C[j])  # C - D F <= t
        if gi == 0:
            cost[off : off + len(g)] = 1.0
        else:
            row = np.zeros(m)
            row[off : off + len(g)] = 1.0
            A_ub.append(row)
            b_ub.append(hold[gi - 1][1])
        off += len(g)
    bounds = [*_bounds(config), *[(0, None)] * (m - n)]
    res = linprog(cost, A_ub=np.array(A_ub), b_ub=b_ub, bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return float(res.fun), res.x[:n]


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_unknown_policy_lists_the_valid_ones(paper16, name):
    with pytest.raises(
        ta.OptionError,
        match="unknown saturation policy 'dir'.*valid: nearest, direction, torque_first",
    ):
        ta.allocator(name, paper16, saturation="dir")


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_demands_in_reach_do_not_depend_on_the_policy(paper16, table1, name):
    ref = ta.allocator(name, paper16)
    for policy in POLICIES[1:]:
        alloc = ta.allocator(name, paper16, saturation=policy)
        for _, w in table1:
            a, b = alloc.allocate(w), ref.allocate(w)
            assert a.status is b.status is ta.Status.OPTIMAL
            np.testing.assert_allclose(a.thrusts, b.thrusts, atol=1e-12)


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_direction_keeps_the_direction_and_the_largest_fraction(name):
    rng = np.random.default_rng(21)
    checked = 0
    for _ in range(4):
        config = random_layout(rng, int(rng.integers(8, 11)), f_max=rng.uniform(0.5, 2))
        alloc = ta.allocator(name, config, saturation="direction")
        for C in _out_of_reach(rng, config):
            a = alloc.allocate(C)
            lam = _scipy_lambda(config, C)
            if lam >= 1 - 1e-9:
                assert a.status is ta.Status.OPTIMAL
                continue
            assert a.status is ta.Status.SATURATED, a.message
            # D F = lambda C: along C, with the largest lambda scipy finds
            np.testing.assert_allclose(a.achieved, lam * C, atol=1e-7 * np.abs(C).max())
            assert f"lambda = {lam:.4g}"[:14] in a.message
            assert np.all(a.thrusts >= config.f_min - 1e-12)
            assert np.all(a.thrusts <= config.f_max * (1 + 1e-9))
            if name == "lp":  # least fuel at that lambda
                fuel = _scipy_fuel_at(config, a.achieved)
                assert a.fuel == pytest.approx(fuel, rel=1e-7)
            checked += 1
    assert checked >= 6


def test_direction_qp_is_the_least_norm_at_lambda():
    """qp direction: min ||F / f_max|| with D F = lambda C, against cvxpy (Clarabel)."""
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(22)
    checked = 0
    for _ in range(3):
        config = random_layout(rng, 9, f_max=1.0)
        alloc = ta.allocator("qp", config, saturation="direction")
        for C in _out_of_reach(rng, config, 2):
            a = alloc.allocate(C)
            if a.status is not ta.Status.SATURATED:
                continue
            lam = _scipy_lambda(config, C)
            np.testing.assert_allclose(a.achieved, lam * C, atol=1e-7 * np.abs(C).max())
            # the least norm that makes the same wrench (cvxpy, Clarabel)
            F = cp.Variable(config.n)
            prob = cp.Problem(
                cp.Minimize(cp.sum_squares(F)),
                [a.achieved == config.D @ F, config.f_min <= F, config.f_max >= F],
            )
            prob.solve(solver=cp.CLARABEL)
            assert prob.status == "optimal"
            np.testing.assert_allclose(a.thrusts, F.value, atol=1e-4)
            assert np.sum(a.thrusts**2) <= prob.value * (1 + 1e-6) + 1e-9
            checked += 1
    assert checked >= 3


def test_torque_first_lp_against_a_lexicographic_scipy_formulation():
    rng = np.random.default_rng(23)
    checked = 0
    for _ in range(4):
        config = random_layout(rng, int(rng.integers(8, 11)), f_max=1.0)
        alloc = ta.allocator("lp", config, saturation="torque_first")
        for C in _out_of_reach(rng, config):
            a = alloc.allocate(C)
            if a.status is not ta.Status.SATURATED:
                continue
            e_t, _ = _l1_epigraph(config, C, [0, 1, 2])
            e_f, _ = _l1_epigraph(config, C, [3, 4, 5], hold=[([0, 1, 2], e_t + 1e-9)])
            r = a.residual
            assert np.abs(r[:3]).sum() == pytest.approx(e_t, abs=1e-7)
            assert np.abs(r[3:]).sum() == pytest.approx(e_f, rel=1e-6, abs=1e-7)
            # then least fuel with both held
            n = config.n
            res = linprog(
                np.r_[np.ones(n), np.zeros(6)],
                A_ub=np.vstack(
                    [
                        np.hstack([config.D, -np.eye(6)]),
                        np.hstack([-config.D, -np.eye(6)]),
                        np.r_[np.zeros(n), 1, 1, 1, 0, 0, 0][None, :],
                        np.r_[np.zeros(n), 0, 0, 0, 1, 1, 1][None, :],
                    ]
                ),
                b_ub=np.r_[C, -C, e_t + 1e-8, e_f + 1e-8],
                bounds=[*_bounds(config), *[(0, None)] * 6],
                method="highs",
            )
            assert res.status == 0
            assert a.fuel == pytest.approx(res.fun, rel=1e-6, abs=1e-6)
            checked += 1
    assert checked >= 6


def test_torque_first_qp_against_cvxpy():
    """Least L2 torque error, then least force error with it held (cvxpy, Clarabel)."""
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(24)
    checked = 0
    for _ in range(3):
        config = random_layout(rng, 9, f_max=1.0)
        alloc = ta.allocator("qp", config, saturation="torque_first")
        A, B = config.D[:3], config.D[3:]
        for C in _out_of_reach(rng, config, 2):
            a = alloc.allocate(C)
            if a.status is not ta.Status.SATURATED:
                continue
            F = cp.Variable(config.n)
            box = [config.f_min <= F, config.f_max >= F]
            p1 = cp.Problem(cp.Minimize(cp.norm(A @ F - C[:3])), box)
            p1.solve(solver=cp.CLARABEL)
            e_t = p1.value
            p2 = cp.Problem(
                cp.Minimize(cp.norm(B @ F - C[3:])),
                [*box, cp.norm(A @ F - C[:3]) <= e_t + 1e-9],
            )
            p2.solve(solver=cp.CLARABEL)
            e_f = p2.value
            assert a.residual_torque == pytest.approx(e_t, abs=1e-5)
            # a torque error held 1e-9 looser buys ~sqrt(1e-9) of force error (tangential)
            assert a.residual_force == pytest.approx(e_f, abs=5e-5), (e_t, a.residual_torque)
            checked += 1
    assert checked >= 3


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("name", ["lp", "qp"])
def test_paper_demand_5_twice_out_of_reach(paper16, table1, name, policy):
    C = 2.5 * table1.wrenches[4]
    a = ta.allocator(name, paper16, saturation=policy).allocate(C)
    assert a.status is ta.Status.SATURATED
    assert a.message.startswith("demand outside the attainable set")
    if policy == "direction":
        cos = a.achieved @ C / np.linalg.norm(a.achieved) / np.linalg.norm(C)
        assert cos == pytest.approx(1.0, abs=1e-12)
        assert np.linalg.norm(a.achieved) / np.linalg.norm(C) == pytest.approx(
            _scipy_lambda(paper16, C), rel=1e-7
        )
    if policy == "torque_first":
        assert a.residual_torque < 1e-7


def test_direction_without_any_lambda_falls_back_to_nearest(paper16):
    """Stuck thrusters can keep every wrench along the demand out of reach."""
    alloc = ta.allocator("lp", paper16, saturation="direction")
    # T1 stuck on (+Fx) and T5, T6 (the -Fx thrusters) off: +Fx that no one can undo
    fixed = {"T1": 0.01, "T5": 0.0, "T6": 0.0}
    alloc.set_limits(fixed, fixed)
    C = np.array([0.0, 0.0, 0.0, -0.01, 0.0, 0.0])  # -Fx: not even lambda = 0 works
    a = alloc.allocate(C)
    assert a.status is ta.Status.SATURATED
    assert "no thrusts make a wrench along the demand" in a.message
    assert "nearest instead" in a.message


def test_policy_sweep_and_its_figure(paper16, table1, tmp_path):
    from thrustalloc.allocators.saturation import policy_sweep

    plots = pytest.importorskip("thrustalloc.plots")
    records = policy_sweep(paper16, table1.wrenches[4], [0.5, 1.0, 2.0, 3.0])
    assert len(records) == 2 * 3 * 4
    for r in records:
        if r["scale"] <= 1.0:
            assert r["status"] == "optimal" and r["angle_deg"] < 1e-3  # qp: eps-regularised
        else:
            assert r["status"] == "saturated"
        if r["policy"] == "direction" and r["scale"] > 1.0:
            assert r["angle_deg"] < 1e-6  # the direction is kept
            assert r["along"] == pytest.approx(1.0 / r["scale"], rel=1e-6)
    fig = plots.plot_saturation(records, reach=1.0)
    assert len(fig.axes) == 3
    assert all(len(ax.get_lines()) == 6 + 1 for ax in fig.axes)  # 6 curves + the reach line
    path = plots.save_figure(fig, tmp_path / "saturation.png")
    assert path.stat().st_size > 0
    with pytest.raises(ValueError, match="no records"):
        plots.plot_saturation([])

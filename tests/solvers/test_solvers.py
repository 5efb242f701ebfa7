"""Tests of the neutral solver layer (``thrustalloc.solvers``)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import qp_reference, random_lp
from scipy.optimize import linprog

import thrustalloc.solvers as S
from thrustalloc.errors import BackendError, BackendNotFound
from thrustalloc.solvers import (
    LP,
    QP,
    Solution,
    SolverStatus,
    available_backends,
    get_backend,
    registry,
)
from thrustalloc.solvers.base import Backend, Prepared

LP_BACKENDS = available_backends("lp")
QP_BACKENDS = available_backends("qp")
# backends whose hot path costs milliseconds: fewer random problems for them
SLOW = ("cvxpy:", "qpsolvers:")


def _count(name: str, fast: int, slow: int) -> int:
    return slow if name.startswith(SLOW) or get_backend(name).approximate else fast


def _approx(name: str, kind: str) -> bool:
    return get_backend(name).is_approximate(kind)


def solve_once(problem, name):
    """Prepare and solve once (what the deprecated ``thrustalloc.solvers.solve`` did)."""
    return get_backend(name).prepare(problem).solve()


# -- random problems (random_lp: conftest) --------------------------------------------------
def lp_reference(lp: LP):
    return linprog(
        lp.c,
        A_eq=lp.A_eq,
        b_eq=lp.b_eq,
        A_ub=lp.A_ub,
        b_ub=lp.b_ub,
        bounds=list(zip(lp.lb, lp.ub)),
        method="highs",
    )


def random_qp(rng, n=16, m_eq=0, rank=None, eps=1.0):
    if rank is None:
        M = rng.standard_normal((n, n))
        P = M.T @ M / n + eps * np.eye(n)
    else:
        D = rng.standard_normal((rank, n))
        P = D.T @ D + eps * np.eye(n)
    P = 0.5 * (P + P.T)
    x_star = rng.uniform(-0.5, 1.5, n)  # unconstrained minimiser partly outside the box
    q = -P @ x_star
    kw = {}
    if m_eq:
        A = rng.standard_normal((m_eq, n))
        kw.update(A_eq=A, b_eq=A @ rng.uniform(0, 1, n))
    return QP(P, q, lb=np.zeros(n), ub=np.ones(n), **kw)


def check_feasible(problem, sol: Solution, eq_tol: float) -> None:
    """Bounds to 1e-9 for an exact backend; an approximate one (eq_tol 1e-4) to 1e-6."""
    x = sol.x
    bound_tol = 1e-9 if eq_tol < 1e-6 else 1e-6
    assert x.shape == (problem.n,)
    assert np.all(x >= problem.lb - bound_tol)
    assert np.all(x <= problem.ub + bound_tol)
    if problem.A_eq is not None:
        assert np.max(np.abs(problem.A_eq @ x - problem.b_eq)) <= eq_tol
    if problem.A_ub is not None:
        assert np.max(problem.A_ub @ x - problem.b_ub) <= eq_tol


# -- LP --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", LP_BACKENDS)
def test_lp_objective_matches_highs(name):
    rng = np.random.default_rng(1)
    tol = 1e-4 if _approx(name, "lp") else 1e-8
    count = _count(name, 40, 8)
    kinds = ("eq", "eq_ub", "box", "degenerate")
    failed = 0
    for i in range(count):
        kind = kinds[i % 4]
        lp = random_lp(
            rng,
            n=int(rng.integers(10, 41)),
            m_eq=6,
            m_ub=3 if kind == "eq_ub" else 0,
            degenerate=kind == "degenerate",
            box_only=kind == "box",
        )
        ref = lp_reference(lp)
        assert ref.status == 0
        sol = solve_once(lp, name)
        if _approx(name, "lp") and sol.status is SolverStatus.FAILED:
            failed += 1  # first-order method out of iterations at tight tolerances
            continue
        assert sol.status is SolverStatus.OPTIMAL, (i, kind, sol.raw_status)
        assert sol.backend == name
        assert abs(sol.objective - ref.fun) <= tol * max(1.0, abs(ref.fun)), (i, kind)
        assert sol.objective == pytest.approx(float(lp.c @ sol.x), abs=1e-12)
        check_feasible(lp, sol, 1e-4 if _approx(name, "lp") else 1e-7)
        assert sol.solve_time > 0
    assert failed <= count // 2


@pytest.mark.parametrize("name", LP_BACKENDS)
def test_lp_infeasible_is_not_optimal(name):
    rng = np.random.default_rng(2)
    lp0 = random_lp(rng, n=12, m_eq=5)
    A = np.vstack([lp0.A_eq, np.ones(12)])
    b = np.concatenate([lp0.b_eq, [lp0.ub.sum() + 1.0]])  # sum x > sum ub: infeasible
    lp = LP(lp0.c, A_eq=A, b_eq=b, lb=lp0.lb, ub=lp0.ub)
    assert lp_reference(lp).status == 2
    sol = solve_once(lp, name)
    assert sol.status is not SolverStatus.OPTIMAL
    if not name.startswith(SLOW) and not _approx(name, "lp"):
        assert sol.status is SolverStatus.INFEASIBLE
    assert np.all(np.isnan(sol.x)) and np.isnan(sol.objective)


@pytest.mark.parametrize("name", LP_BACKENDS)
def test_lp_prepared_updates_equal_fresh_solves(name):
    rng = np.random.default_rng(3)
    lp = random_lp(rng, n=16, m_eq=6)
    prepared = get_backend(name).prepare(lp)
    assert prepared.problem is lp
    first = prepared.solve()
    assert first.objective == pytest.approx(solve_once(lp, name).objective, rel=1e-9, abs=1e-9)
    tol = 1e-4 if _approx(name, "lp") else 1e-8
    for i in range(_count(name, 30, 5)):
        x0 = rng.uniform(0, 1, 16) * lp.ub
        kw = {"b_eq": lp.A_eq @ x0}
        if i % 3 == 1:
            kw["c"] = rng.uniform(-1, 2, 16)
        if i % 3 == 2:
            kw["ub"] = np.maximum(lp.ub * rng.uniform(0.8, 1.2, 16), x0)
        if i % 7 == 6:  # an infeasible step in the middle must not spoil the next ones
            bad = prepared.solve(b_eq=lp.A_eq @ x0 + 100.0)
            assert bad.status is not SolverStatus.OPTIMAL
        sol = prepared.solve(**kw)
        if _approx(name, "lp") and sol.status is SolverStatus.FAILED:
            continue
        fresh_lp = LP(
            kw.get("c", prepared.cost),
            A_eq=lp.A_eq,
            b_eq=kw["b_eq"],
            lb=lp.lb,
            ub=prepared.ub,
        )
        ref = lp_reference(fresh_lp)
        fresh = solve_once(fresh_lp, name)
        assert sol.status is SolverStatus.OPTIMAL
        if fresh.status is SolverStatus.OPTIMAL:
            assert abs(sol.objective - fresh.objective) <= tol * max(1.0, abs(ref.fun))
        assert abs(sol.objective - ref.fun) <= tol * max(1.0, abs(ref.fun))
    # the problem the Prepared was made for is untouched
    assert np.array_equal(prepared.problem.b_eq, lp.b_eq)


# -- QP --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", QP_BACKENDS)
def test_qp_minimiser_matches_quadprog(name):
    rng = np.random.default_rng(4)
    tol = 1e-3 if _approx(name, "qp") else 1e-6
    for i in range(_count(name, 30, 6)):
        qp = random_qp(rng, n=int(rng.integers(10, 41)), m_eq=6 if i % 2 else 0)
        ref = qp_reference(qp)
        sol = solve_once(qp, name)
        assert sol.status is SolverStatus.OPTIMAL, (i, sol.raw_status)
        assert np.max(np.abs(sol.x - ref)) <= tol, i
        x = sol.x
        assert sol.objective == pytest.approx(0.5 * x @ qp.P @ x + qp.q @ x, abs=1e-12)
        check_feasible(qp, sol, 1e-4 if _approx(name, "qp") else 1e-7)


@pytest.mark.parametrize("name", QP_BACKENDS)
def test_qp_ill_conditioned(name):
    rng = np.random.default_rng(5)
    for i in range(_count(name, 30, 6)):
        qp = random_qp(rng, n=16, rank=6, eps=1e-6)
        ref = qp_reference(qp)
        sol = solve_once(qp, name)
        assert sol.status is SolverStatus.OPTIMAL, (i, sol.raw_status)
        f_ref = 0.5 * ref @ qp.P @ ref + qp.q @ ref
        f_tol = 1e-3 if get_backend(name).approximate >= {"lp", "qp"} else 1e-7
        assert sol.objective <= f_ref + f_tol * max(1.0, abs(f_ref)), i
        # backends labelled approximate for QPs are so because of this very test
        if not _approx(name, "qp"):
            assert np.max(np.abs(sol.x - ref)) <= 1e-6, i


@pytest.mark.parametrize("name", QP_BACKENDS)
def test_qp_prepared_updates_equal_fresh_solves(name):
    rng = np.random.default_rng(6)
    qp = random_qp(rng, n=16, m_eq=3)
    prepared = get_backend(name).prepare(qp)
    tol = 1e-3 if _approx(name, "qp") else 1e-6
    for i in range(_count(name, 20, 4)):
        q = rng.standard_normal(16)
        kw = {"q": q}
        if i % 2:
            kw["b_eq"] = qp.A_eq @ rng.uniform(0, 1, 16)
        sol = prepared.solve(**kw)
        fresh_qp = QP(qp.P, q, A_eq=qp.A_eq, b_eq=prepared.b_eq, lb=qp.lb, ub=qp.ub)
        fresh = solve_once(fresh_qp, name)
        assert sol.status is SolverStatus.OPTIMAL and fresh.status is SolverStatus.OPTIMAL
        assert np.max(np.abs(sol.x - fresh.x)) <= tol
        assert np.max(np.abs(sol.x - qp_reference(fresh_qp))) <= tol


def test_vectors_of_the_wrong_kind_or_shape_are_refused():
    lp = random_lp(np.random.default_rng(7), n=8, m_eq=2)
    prepared = get_backend(LP_BACKENDS[0]).prepare(lp)
    with pytest.raises(ValueError, match="takes c as cost"):
        prepared.solve(q=np.ones(8))
    with pytest.raises(ValueError, match="no inequality rows"):
        prepared.solve(b_ub=np.ones(2))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        prepared.solve(b_eq=np.ones(3))


def test_lp_given_to_a_qp_only_backend_is_refused():
    qp_only = [b for b in S.all_backends() if b.kinds == {"qp"} and b.available()]
    if not qp_only:
        pytest.skip("no QP-only backend installed")
    with pytest.raises(ValueError, match="does not solve LP"):
        qp_only[0].prepare(random_lp(np.random.default_rng(8)))


# -- registry --------------------------------------------------------------------------------
def test_unknown_backend_lists_valid_names():
    with pytest.raises(BackendNotFound, match="unknown solver backend 'no-such-solver'") as info:
        get_backend("no-such-solver")
    for b in S.all_backends():
        assert b.name in str(info.value)
    assert isinstance(info.value, ImportError)


def test_a_name_registers_once():
    with pytest.raises(ValueError, match="'highs' is empty or already registered"):
        registry.register(get_backend("highs"))
    assert [b.name for b in S.all_backends()].count("highs") == 1


def test_the_neutral_face_exports_no_backend_specific_and_no_deprecated_name():
    assert "elastic_chain" not in S.__all__ and not hasattr(S, "elastic_chain")
    assert "solve" not in S.__all__


def test_solve_once_is_deprecated_and_still_answers():
    lp = random_lp(np.random.default_rng(13), n=8, m_eq=2)
    with pytest.warns(DeprecationWarning, match=r"get_backend\(backend\)\.prepare"):
        sol = S.solve(lp, "highs")
    ref = lp_reference(lp)
    assert sol.status is SolverStatus.OPTIMAL
    assert sol.objective == pytest.approx(ref.fun, rel=1e-9)


def test_missing_backend_names_pip_command(monkeypatch):
    class Missing(Backend):
        name = "missing"
        kinds = frozenset({"lp"})
        requires = ("thrustalloc_no_such_module_xyz",)
        install = "pip install thrustalloc-no-such-module-xyz"

        def _prepare(self, problem, settings):  # pragma: no cover - never reached
            raise AssertionError

    monkeypatch.setitem(registry._REGISTRY, "missing", Missing())
    with pytest.raises(BackendNotFound, match="pip install thrustalloc-no-such-module-xyz"):
        get_backend("missing")
    with pytest.raises(BackendNotFound, match="pip install"):
        Missing().prepare(random_lp(np.random.default_rng(9)))
    assert "missing" in [b.name for b in S.all_backends()]


def test_available_backends_are_stable_and_filtered():
    names = available_backends()
    assert names == available_backends()
    order = [b.name for b in S.all_backends()]
    assert names == [n for n in order if n in names]
    assert set(LP_BACKENDS) | set(QP_BACKENDS) == set(names)
    for n in LP_BACKENDS:
        assert "lp" in get_backend(n).kinds
    for n in QP_BACKENDS:
        assert "qp" in get_backend(n).kinds
    for b in S.all_backends():
        assert b.install.startswith("pip install")
        assert b.kinds and b.kinds <= {"lp", "qp"}


def test_import_loads_no_solver_package():
    code = (
        "import sys, thrustalloc.solvers as s\n"
        "s.available_backends(); s.all_backends()\n"
        "bad = [m for m in ('cvxpy', 'osqp', 'clarabel', 'daqp', 'highspy', 'qpsolvers',"
        " 'scipy.optimize', 'quadprog', 'scs', 'numba', 'llvmlite') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# -- errors ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name", [n for n in ("daqp", "osqp", "clarabel", "highs") if n in LP_BACKENDS]
)
def test_bad_setting_is_a_backend_error(name):
    lp = random_lp(np.random.default_rng(10), n=8, m_eq=2)
    with pytest.raises(BackendError, match=name):
        get_backend(name).prepare(lp, no_such_setting_xyz=1)


def test_error_while_solving_is_a_backend_error():
    name = LP_BACKENDS[0]
    prepared = get_backend(name).prepare(random_lp(np.random.default_rng(11), n=8, m_eq=2))

    def boom(changed):
        raise ZeroDivisionError("backend exploded")

    prepared._solve = boom
    with pytest.raises(BackendError, match="backend exploded") as info:
        prepared.solve()
    assert name in str(info.value)
    assert isinstance(info.value.__cause__, ZeroDivisionError)


def test_prepared_is_abstract():
    with pytest.raises(TypeError, match="abstract"):
        Prepared("x", random_lp(np.random.default_rng(12)))  # type: ignore[abstract]

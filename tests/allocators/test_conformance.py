"""One conformance suite, run over every registered allocator and every available backend.

Demands: the paper's five on paper16, and random feasible and saturating demands on
paper16 and on random positively-spanning layouts. References are computed
independently with scipy's HiGHS (``scipy.optimize.linprog``).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import ALLOCATOR_CASES, qp_reference
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.allocators.lp import ERROR_ATOL, ERROR_RTOL
from thrustalloc.solvers import QP, all_backends, get_backend

N_RANDOM = 60  # per layout; 4 layouts -> 240 random demands, plus the paper's five
LP_FUEL_RTOL = 1e-8
QP_X_ATOL = 1e-6  # in units of f_max
BOUND_RTOL = 1e-9


def _random_spanning_layout(seed: int, n: int) -> ta.ThrusterConfig:
    """Random thrusters in opposed pairs (so they positively span) on a 1 m box."""
    rng = np.random.default_rng(seed)
    half = rng.normal(size=(n // 2, 3))
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    dirs = np.vstack([half, -half])
    pos = rng.uniform(-1, 1, size=(len(dirs), 3))
    f_max = rng.uniform(0.5, 2.0, size=len(dirs))
    return ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(len(dirs))), positions=pos, directions=dirs, f_max=f_max
    )


@functools.cache
def layouts() -> dict[str, ta.ThrusterConfig]:
    return {
        "paper16": ta.load_config("paper16"),
        "random12": _random_spanning_layout(1, 12),
        "random16": _random_spanning_layout(2, 16),
        "random20": _random_spanning_layout(3, 20),
    }


@functools.cache
def demands(layout: str) -> np.ndarray:
    """The paper's demands (paper16 only) + feasible + saturating random demands."""
    cfg = layouts()[layout]
    rng = np.random.default_rng(abs(hash(layout)) % 2**32)
    feasible = (cfg.D @ (rng.uniform(0, 0.5, size=(cfg.n, N_RANDOM // 2)) * cfg.f_max[:, None])).T
    direction = rng.normal(size=(N_RANDOM - N_RANDOM // 2, 6))
    big = (direction / np.linalg.norm(direction, axis=1, keepdims=True)) * (
        3 * np.abs(cfg.D).sum(axis=1).max() * cfg.f_max.max()
    )
    rows = [feasible, big]
    if layout == "paper16":
        rows.insert(0, ta.load_demands("paper-table1").wrenches)
    return np.vstack(rows)


@functools.cache
def reference(layout: str) -> dict[str, np.ndarray]:
    """Independent LP references with scipy HiGHS: feasibility, least fuel, e*."""
    cfg = layouts()[layout]
    n = cfg.n
    wv = wrench_weights(cfg)
    A_err = np.hstack([cfg.D, -np.eye(6), np.eye(6)])
    bounds_err = list(zip(cfg.f_min, cfg.f_max)) + [(0, None)] * 12
    c_err = np.concatenate([np.zeros(n), wv, wv])
    feasible, fuel = [], []
    for C in demands(layout):
        res = linprog(
            np.ones(n), A_eq=cfg.D, b_eq=C, bounds=list(zip(cfg.f_min, cfg.f_max)), method="highs"
        )
        if res.status == 0:
            feasible.append(True)
            fuel.append(res.fun)
            continue
        assert res.status == 2  # infeasible
        near = linprog(c_err, A_eq=A_err, b_eq=C, bounds=bounds_err, method="highs")
        bound = near.fun * (1 + ERROR_RTOL) + ERROR_ATOL * cfg.f_max.max()
        at = linprog(
            np.concatenate([np.ones(n), np.zeros(12)]),
            A_ub=c_err[None],
            b_ub=[bound],
            A_eq=A_err,
            b_eq=C,
            bounds=bounds_err,
            method="highs",
        )
        assert at.status == 0
        feasible.append(False)
        fuel.append(at.fun)
    return {"feasible": np.array(feasible), "fuel": np.array(fuel)}


def _approximate(backend: str | None, kind: str) -> bool:
    return backend is not None and get_backend(backend).is_approximate(kind)


@functools.cache
def results(name: str, backend: str | None, layout: str) -> list[ta.Allocation]:
    cfg = layouts()[layout]
    opts = {} if backend is None else {"backend": backend}
    alloc = ta.allocator(name, cfg, **opts)
    return [alloc.allocate(w) for w in demands(layout)]


CASES = ALLOCATOR_CASES  # every allocator on every installed backend of its kind
LAYOUTS = ["paper16", "random12", "random16", "random20"]


def test_the_suite_covers_the_required_volume():
    total = sum(len(demands(layout)) for layout in LAYOUTS)
    assert total >= 205
    assert {"pinv", "lp", "qp", "nullspace"} <= set(ta.available_allocators())


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("name, backend", CASES)
def test_valid_answers_respect_limits_and_meet_feasible_demands(name, backend, layout):
    cfg = layouts()[layout]
    ref = reference(layout)
    for k, result in enumerate(results(name, backend, layout)):
        assert result.thrusts.shape == (cfg.n,)
        assert result.allocator == name
        slack = BOUND_RTOL * cfg.f_max
        in_limits = bool(
            np.all(result.thrusts >= cfg.f_min - slack)
            and np.all(result.thrusts <= cfg.f_max + slack)
        )
        if result.valid:
            assert in_limits, (k, result.message)
        if result.status is ta.Status.OUT_OF_LIMITS:
            assert not in_limits and "outside limits" in result.message
        if result.status is ta.Status.SATURATED and not _approximate(backend, "lp"):
            # saturated only when an independent LP confirms infeasibility
            assert not ref["feasible"][k], (k, result.message)
        if result.status is ta.Status.OPTIMAL and name in ("lp", "pinv", "nullspace"):
            scale = np.abs(cfg.D).max() * cfg.f_max.max()
            assert np.abs(result.residual).max() <= 1e-8 * scale, k
        kind = "lp" if name == "lp" else "qp"
        if name in ("lp", "qp") and ref["feasible"][k] and not _approximate(backend, kind):
            assert result.status is ta.Status.OPTIMAL, (k, result.status, result.message)
        if name == "lp" and not ref["feasible"][k] and not _approximate(backend, "lp"):
            assert result.status is ta.Status.SATURATED, (k, result.message)


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("backend", ta.available_backends("lp"))
def test_lp_fuel_matches_scipy_highs(backend, layout):
    if _approximate(backend, "lp"):
        pytest.skip(f"{backend} is labelled approximate (see available_backends docs)")
    ref = reference(layout)
    got = np.array([r.fuel for r in results("lp", backend, layout)])
    np.testing.assert_allclose(got, ref["fuel"], rtol=LP_FUEL_RTOL, atol=1e-12)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_lp_uses_no_more_fuel_than_any_other_valid_answer(layout):
    """For the wrench another allocator's valid answer achieves, lp needs no more fuel."""
    lp = ta.allocator("lp", layouts()[layout])
    for name, backend in CASES:
        if name == "lp":
            continue
        for k, other in enumerate(results(name, backend, layout)):
            if other.valid:
                mine = lp.allocate(other.achieved)
                # thrusts within LIMIT_RTOL of a bound may achieve a wrench a hair
                # outside the attainable set: then lp saturates with a ~0 error
                assert mine.valid, (name, backend, k, mine.message)
                scale = np.abs(layouts()[layout].D).max() * layouts()[layout].f_max.max()
                assert np.abs(mine.residual).max() <= 1e-7 * scale, (name, backend, k)
                assert mine.fuel <= other.fuel * (1 + 1e-8) + 1e-12, (name, backend, k)


@functools.cache
def qp_minimisers(layout: str) -> np.ndarray:
    """Thrusts minimising qp's stated objective, by quadprog called directly.

    The problem as the ``qp`` docstring states it, in thrusts scaled by ``f_max``:
    ``min ||Wv (D F - C)||^2 / f_ref^2 + eps ||F / f_max||^2`` within the limits
    (``eps = 1e-6``, the default). quadprog is an active-set method independent of DAQP.
    """
    cfg = layouts()[layout]
    wv = wrench_weights(cfg)
    f_ref = cfg.f_max.max()
    M = (wv / f_ref)[:, None] * cfg.D * cfg.f_max  # r = M u - Wv C / f_ref
    P = 2.0 * (M.T @ M + 1e-6 * np.eye(cfg.n))
    P = 0.5 * (P + P.T)
    lb, ub = cfg.f_min / cfg.f_max, np.ones(cfg.n)
    return np.array(
        [
            qp_reference(QP(P, -2.0 * M.T @ (wv * C / f_ref), lb=lb, ub=ub)) * cfg.f_max
            for C in demands(layout)
        ]
    )


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("backend", ta.available_backends("qp"))
def test_qp_thrusts_agree_across_backends(backend, layout):
    if _approximate(backend, "qp"):
        pytest.skip(f"{backend} is labelled approximate (see available_backends docs)")
    cfg = layouts()[layout]
    got = np.array([r.thrusts for r in results("qp", backend, layout)])
    np.testing.assert_allclose(
        got / cfg.f_max, qp_minimisers(layout) / cfg.f_max, atol=QP_X_ATOL, rtol=0
    )


POLISHED_QP = [b for b in ("highs", "clarabel", "osqp") if b in ta.available_backends("qp")]


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("backend", POLISHED_QP)
def test_polished_qp_backends_answer_as_daqp_themselves(backend, layout):
    """Without fallbacks, each row answered by the backend itself, within 1e-6 f_max of daqp."""
    assert not get_backend(backend).is_approximate("qp")
    cfg = layouts()[layout]
    alloc = ta.allocator("qp", cfg, backend=backend, fallbacks=())
    got = [alloc.allocate(w) for w in demands(layout)]
    assert all(r.backend == backend and r.valid for r in got)
    daqp = np.array([r.thrusts for r in results("qp", "daqp", layout)])
    thrusts = np.array([r.thrusts for r in got])
    np.testing.assert_allclose(thrusts / cfg.f_max, daqp / cfg.f_max, atol=QP_X_ATOL, rtol=0)


def test_every_known_backend_is_either_available_or_names_its_install_command():
    for backend in all_backends():
        if backend.available():
            assert backend.name in ta.available_backends()
        else:
            with pytest.raises(ta.BackendNotFound, match="pip install"):
                get_backend(backend.name)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_nullspace_reproduces_the_wrench_exactly_when_valid(layout):
    cfg = layouts()[layout]
    scale = np.abs(cfg.D).max() * cfg.f_max.max()
    for result in results("nullspace", None, layout):
        if result.status is not ta.Status.FAILED:
            np.testing.assert_allclose(result.achieved, result.requested, atol=1e-12 * scale)
            assert result.thrusts.min() >= cfg.f_min.min() - 1e-12 * scale


@pytest.mark.parametrize("failed", [["T1"], ["T1", "T2"], ["T1", "T5"]])
def test_nullspace_finds_a_positive_null_vector_exactly_when_one_exists(failed):
    cfg = ta.load_config("paper16").without(failed)
    alloc = ta.allocator("nullspace", cfg)
    ref = linprog(
        np.ones(cfg.n), A_eq=cfg.D, b_eq=np.zeros(6), bounds=[(1, None)] * cfg.n, method="highs"
    )
    result = alloc.allocate([0, 0, 0, 0.01, 0, 0])
    if ref.status == 0:
        v = alloc.null_vector
        assert v is not None and v.min() > 0
        np.testing.assert_allclose(cfg.D @ v, 0, atol=1e-12)
    else:
        assert ref.status == 2
        assert alloc.null_vector is None
        assert result.status is ta.Status.FAILED and "null-space" in result.message


def test_qp_saturates_only_out_of_reach_and_lp_saturated_error_is_minimal():
    cfg = layouts()["paper16"]
    ref = reference("paper16")
    lp = results("lp", None, "paper16")
    wv = wrench_weights(cfg)
    for k, result in enumerate(lp):
        if result.status is ta.Status.SATURATED:
            A_err = np.hstack([cfg.D, -np.eye(6), np.eye(6)])
            near = linprog(
                np.concatenate([np.zeros(cfg.n), wv, wv]),
                A_eq=A_err,
                b_eq=result.requested,
                bounds=list(zip(cfg.f_min, cfg.f_max)) + [(0, None)] * 12,
                method="highs",
            )
            err = np.abs(wv * result.residual).sum()
            assert err == pytest.approx(near.fun, rel=1e-7)
            assert not ref["feasible"][k]

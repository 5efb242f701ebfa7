"""Per-cycle limits: set_limits / reset_limits, the rate limit, failures as limits."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from conftest import random_layout
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators.failed import FailedAllocator, failed_allocator
from thrustalloc.diagnostics import characteristic_length
from thrustalloc.failures import apply_failures, failure_limits

#: (allocator, backend) pairs with exact answers; None = closed form.
EXACT = [
    ("pinv", None),
    ("nullspace", None),
    ("lp", "simplex"),
    ("lp", "highs"),
    ("qp", "daqp"),
    ("qp", "qpsolvers:quadprog"),
]


def _build(name: str, backend: str | None, config: ta.ThrusterConfig, **opts) -> ta.Allocator:
    if backend is not None:
        opts["backend"] = backend
    return ta.allocator(name, config, **opts)


def _random_limits(rng: np.random.Generator, config: ta.ThrusterConfig):
    """Narrower limits (f_min < f_max), keeping the largest rated f_max somewhere."""
    f_max = config.f_max * rng.uniform(0.3, 1.0, config.n)
    f_min = f_max * rng.uniform(0.0, 0.5, config.n) * (rng.random(config.n) < 0.5)
    k = int(np.argmax(config.f_max))
    f_max[k] = config.f_max[k]  # same f_ref, so the solved problems scale alike
    return f_min, f_max


def _fresh(name, backend, config, f_min, f_max, length):
    """An allocator built for a layout that has these limits, solving the same problem."""
    fresh_cfg = ta.ThrusterConfig(
        names=config.names,
        positions=config.positions,
        directions=config.directions,
        f_max=f_max,
        f_min=f_min,
        com=config.com,
    )
    opts = {}
    if name in ("lp", "qp"):
        opts["length"] = length
    if name == "qp":
        # qp regularises thrusts scaled by the rated f_max; the same weights here
        opts["weights"] = f_max / config.f_max
    return _build(name, backend, fresh_cfg, **opts)


def _same_answer(name, a, b, config):
    assert a.status is b.status, (a.message, b.message)
    if name == "lp":
        assert a.fuel == pytest.approx(b.fuel, rel=1e-9, abs=1e-12 * config.f_max.max())
        np.testing.assert_allclose(a.achieved, b.achieved, atol=1e-9 * config.f_max.max())
    else:
        np.testing.assert_allclose(a.thrusts, b.thrusts, atol=1e-6 * config.f_max.max())


def _demands(rng, config, f_min, f_max, k=4):
    """Demands in reach of the limits, and some beyond them."""
    inside = [config.D @ rng.uniform(f_min, f_max) for _ in range(k)]
    outside = [config.D @ rng.uniform(0, config.f_max) * 1.5 for _ in range(k)]
    return inside + outside


@pytest.mark.parametrize(("name", "backend"), EXACT)
def test_same_answers_as_a_fresh_allocator(name, backend):
    rng = np.random.default_rng(sum(map(ord, f"{name}{backend}")))
    for _ in range(3):
        config = random_layout(rng, int(rng.integers(8, 12)), f_max=rng.uniform(0.5, 2.0))
        L = characteristic_length(config)
        alloc = _build(name, backend, config, **({"length": L} if name in ("lp", "qp") else {}))
        for _ in range(2):
            f_min, f_max = _random_limits(rng, config)
            alloc.set_limits(f_min, f_max)
            fresh = _fresh(name, backend, config, f_min, f_max, L)
            for w in _demands(rng, config, f_min, f_max):
                _same_answer(name, alloc.allocate(w), fresh.allocate(w), config)
        alloc.reset_limits()
        plain = _fresh(name, backend, config, config.f_min, config.f_max, L)
        for w in _demands(rng, config, config.f_min, config.f_max, 2):
            _same_answer(name, alloc.allocate(w), plain.allocate(w), config)


@pytest.mark.parametrize(("name", "backend"), EXACT)
def test_off_and_stuck_match_the_reduced_layout(name, backend):
    """f_min = f_max = 0 (off) and = F_s (stuck): the answer of an allocator built for
    the working thrusters on the demand less the stuck thrusters' wrench."""
    rng = np.random.default_rng(5 + len(name))
    for _ in range(3):
        config = random_layout(rng, 11)
        L = characteristic_length(config)
        opts = {"length": L} if name in ("lp", "qp") else {}
        alloc = _build(name, backend, config, **opts)
        off, stuck = rng.choice(config.n, size=3, replace=False)[:2], int(rng.integers(0, 1))
        stuck_i = [i for i in range(config.n) if i not in off][stuck]
        F_s = float(rng.uniform(0.1, 0.9) * config.f_max[stuck_i])
        lo, hi = failure_limits(config, [int(i) for i in off], {stuck_i: F_s})
        alloc.set_limits(lo, hi)
        layout = apply_failures(config, [int(i) for i in off], {stuck_i: F_s})
        inner_opts = dict(opts)
        if name == "qp":
            inner_opts["weights"] = np.ones(layout.working.n)
        reference = FailedAllocator(layout, _build(name, backend, layout.working, **inner_opts))
        for w in _demands(rng, config, *alloc.limits, 3):
            a, b = alloc.allocate(w), reference.allocate(w)
            _same_answer(name, a, b, config)
            assert np.all(a.thrusts[off] == 0.0)
            assert a.thrusts[stuck_i] == F_s


def test_limits_stay_on_the_compiled_simplex(paper16):
    alloc = ta.allocator("lp", paper16)  # default backend: the compiled dual simplex
    prepared = alloc._stages[0].problems[0]
    assert alloc.backend == "simplex" and prepared.kernel
    rng = np.random.default_rng(3)
    for _ in range(20):
        f_max = paper16.f_max * rng.uniform(0.5, 1.0, paper16.n)
        alloc.set_limits(f_max=f_max)
        w = paper16.D @ rng.uniform(0, f_max)
        a = alloc.allocate(w)
        assert a.status is ta.Status.OPTIMAL
        assert alloc._stages[0].problems[0] is prepared  # nothing prepared again
        assert a.backend == "simplex" and a.fallback_reason == ""
        ref = linprog(
            np.ones(paper16.n),
            A_eq=paper16.D,
            b_eq=w,
            bounds=list(zip(paper16.f_min, f_max)),
            method="highs",
        )
        assert a.fuel == pytest.approx(ref.fun, rel=1e-9)
        assert np.all(a.thrusts <= f_max * (1 + 1e-9))
    assert prepared.fallbacks == 0  # every answer from the kernel, none from HiGHS


def test_mapping_keeps_the_others_and_reset(paper16):
    alloc = ta.allocator("lp", paper16)
    alloc.set_limits(f_max={"T3": 0.02, 4: 0.01})
    f_min, f_max = alloc.limits
    assert f_max[2] == 0.02 and f_max[4] == 0.01
    np.testing.assert_array_equal(np.delete(f_max, [2, 4]), np.delete(paper16.f_max, [2, 4]))
    np.testing.assert_array_equal(f_min, paper16.f_min)
    alloc.set_limits(f_min={"T1": 0.001})  # f_max stays as set before
    assert alloc.limits[1][2] == 0.02 and alloc.limits[0][0] == 0.001
    with pytest.raises(ValueError, match="assignment destination is read-only"):
        alloc.limits[1][0] = 1.0  # read-only
    alloc.reset_limits()
    np.testing.assert_array_equal(alloc.limits[0], paper16.f_min)
    np.testing.assert_array_equal(alloc.limits[1], paper16.f_max)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"f_max": {"T3": -0.01}}, r"T3: f_max = -0.01 N is negative"),
        ({"f_min": {"T4": -1e-3}}, r"T4: f_min = -0.001 N is negative"),
        ({"f_max": {"T3": float("nan")}}, r"T3: f_max is nan; give a finite thrust"),
        ({"f_max": np.r_[np.full(15, 0.04), np.inf]}, r"T16: f_max is inf"),
        ({"f_min": {"T2": 0.03}, "f_max": {"T2": 0.01}}, r"T2: f_max = 0.01 N is below f_min"),
        ({"f_max": {"T5": 0.5}}, r"T5: f_max = 0.5 N is above its rated 0.04 N"),
        ({"f_max": {"T99": 0.01}}, r"'T99': unknown; valid names are T1, T2"),
        ({"f_max": np.zeros(3)}, r"f_max: expected shape \(16,\).*found shape \(3,\)"),
        ({"f_max": 0.01}, r"f_max: expected shape \(16,\)"),
        ({"f_max": "T1"}, r"f_max: expected 16 thrusts"),
        ({"f_min": {"T1": "x"}}, r"T1: f_min: expected a number"),
    ],
)
@pytest.mark.parametrize("name", ["pinv", "lp", "qp", "nullspace"])
def test_bad_limits_are_refused_and_change_nothing(paper16, name, kwargs, match):
    alloc = ta.allocator(name, paper16)
    alloc.set_limits(f_max={"T1": 0.03})
    before = [a.copy() for a in alloc.limits]
    with pytest.raises(ta.OptionError, match=match):
        alloc.set_limits(**kwargs)
    for a, b in zip(alloc.limits, before):
        np.testing.assert_array_equal(a, b)


def test_out_of_limits_message_names_the_current_limit(paper16):
    alloc = ta.allocator("pinv", paper16)
    w = np.array([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])  # the paper's demand 3
    alloc.set_limits(f_max=np.full(paper16.n, 0.001))
    a = alloc.allocate(w)
    assert a.status is ta.Status.OUT_OF_LIMITS
    assert "> f_max 0.001 N" in a.message


def test_threads_see_whole_limit_sets(paper16):
    """Concurrent set_limits and allocate: every answer is within one of the sets."""
    alloc = ta.allocator("lp", paper16)
    sets = [np.full(paper16.n, 0.04), np.full(paper16.n, 0.02)]
    sets[1][[0, 5]] = 0.0
    rng = np.random.default_rng(3)
    demands = [paper16.D @ rng.uniform(0, 0.01, paper16.n) for _ in range(50)]
    results: list[ta.Allocation] = []
    errors: list[BaseException] = []

    def work(k: int) -> None:
        try:
            for i, w in enumerate(demands):
                alloc.set_limits(f_max=sets[(i + k) % 2])
                results.append(alloc.allocate(w))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(results) == 200
    for a in results:
        assert a.status in (ta.Status.OPTIMAL, ta.Status.SATURATED)
        within = [np.all(a.thrusts <= s + 1e-12) for s in sets]
        assert any(within)


# ---------------------------------------------------------------------- failures
def test_set_failures_switches_mid_run(paper16):
    rng = np.random.default_rng(4)
    alloc = failed_allocator("lp", paper16)
    demands = [paper16.D @ rng.uniform(0, 0.02, paper16.n) for _ in range(5)]
    for w in demands:
        assert alloc.allocate(w).status is ta.Status.OPTIMAL
    alloc.set_failures(["T2"], {"T7": 0.01})
    fresh = failed_allocator("lp", paper16, ["T2"], {"T7": 0.01})
    for w in demands:
        a, b = alloc.allocate(w), fresh.allocate(w)
        assert a.status is b.status
        assert a.fuel == pytest.approx(b.fuel, rel=1e-9)
        assert a.thrusts[1] == 0.0 and a.thrusts[6] == 0.01
    alloc.set_failures()  # all back
    np.testing.assert_array_equal(alloc.limits[1], paper16.f_max)
    with pytest.raises(ta.OptionError, match="T2 is failed or stuck"):
        failed_allocator("lp", paper16, ["T2"]).set_limits(f_max={"T2": 0.01})


def test_failed_allocator_options_are_for_the_full_layout(paper16):
    w = np.arange(1, paper16.n + 1, dtype=float)
    alloc = failed_allocator("lp", paper16, ["T1"], weights=w)
    assert alloc.options["weights"] == tuple(w)
    assert alloc.inner.options["weights"] == tuple(w[1:])


# ---------------------------------------------------------------------- rate limit
@pytest.mark.parametrize(
    ("opts", "match"),
    [
        ({"max_rate": 0.1}, "max_rate given without dt"),
        ({"dt": 0.1}, "dt = 0.1 given without max_rate"),
        ({"max_rate": -1.0, "dt": 0.1}, "max_rate of T1 is -1.0; give a positive rate"),
        ({"max_rate": np.zeros(3), "dt": 0.1}, r"expected a number or shape \(16,\)"),
        ({"max_rate": 1.0, "dt": 0.0}, "dt must be a positive finite"),
        ({"max_rate": 1.0, "dt": "x"}, r"dt \(s\): expected a number"),
    ],
)
@pytest.mark.parametrize("name", ["lp", "qp"])
def test_bad_rate_options(paper16, name, opts, match):
    with pytest.raises(ta.OptionError, match=match):
        ta.allocator(name, paper16, **opts)


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_rate_limit_keeps_each_step_within_max_rate_dt(paper16, name):
    rate, dt = 0.05, 0.1  # 5 mN per step
    alloc = ta.allocator(name, paper16, max_rate=rate, dt=dt)
    rng = np.random.default_rng(6)
    prev = None
    saturated = 0
    for _ in range(30):
        w = paper16.D @ rng.uniform(0, 0.03, paper16.n)
        a = alloc.allocate(w)
        assert a.status in (ta.Status.OPTIMAL, ta.Status.SATURATED), a.message
        if prev is not None:
            assert np.all(np.abs(a.thrusts - prev) <= rate * dt * (1 + 1e-9) + 1e-12)
            if name == "lp":
                ref = linprog(
                    np.ones(paper16.n),
                    A_eq=paper16.D,
                    b_eq=w,
                    bounds=list(
                        zip(
                            np.maximum(0, prev - rate * dt),
                            np.minimum(paper16.f_max, prev + rate * dt),
                        )
                    ),
                    method="highs",
                )
                assert (ref.status == 0) == (a.status is ta.Status.OPTIMAL)
                if ref.status == 0:
                    assert a.fuel == pytest.approx(ref.fun, rel=1e-9)
        saturated += a.status is ta.Status.SATURATED
        prev = a.thrusts.copy()
    assert saturated > 0  # the rate limit did bind


def test_rate_limit_yields_to_a_thruster_switched_off(paper16):
    alloc = ta.allocator("lp", paper16, max_rate=0.01, dt=0.1)
    w = np.array([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    a = alloc.allocate(w)
    busy = int(np.argmax(a.thrusts))
    assert a.thrusts[busy] > 0.005
    alloc.set_limits({busy: 0.0}, {busy: 0.0})
    b = alloc.allocate(w)
    assert b.thrusts[busy] == 0.0  # the limit is hard, the rate is not
    assert b.valid


def test_set_previous(paper16):
    alloc = ta.allocator("qp", paper16, max_rate=0.01, dt=0.1)
    alloc.set_previous(np.full(paper16.n, 0.04))
    a = alloc.allocate(np.zeros(6))
    assert np.all(a.thrusts >= 0.04 - 0.001 - 1e-12)  # cannot drop faster than 1 mN
    alloc.set_previous(None)
    assert np.all(alloc.allocate(np.zeros(6)).thrusts <= 1e-9)
    with pytest.raises(ta.OptionError, match="expected 16 finite thrusts"):
        alloc.set_previous([1.0])
    with pytest.raises(ta.OptionError, match="no rate limit"):
        ta.allocator("lp", paper16).set_previous(np.zeros(paper16.n))


# ---------------------------------------------------------------------- copies
@pytest.mark.parametrize("name", ["pinv", "lp", "qp", "nullspace"])
def test_pickle_keeps_the_limits_set(paper16, name):
    import pickle

    alloc = ta.allocator(name, paper16)
    alloc.set_limits({"T2": 0.0, "T9": 0.01}, {"T2": 0.0, "T9": 0.01, "T4": 0.02})
    copy = pickle.loads(pickle.dumps(alloc))
    for a, b in zip(copy.limits, alloc.limits):
        np.testing.assert_array_equal(a, b)
    w = np.array([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    x, y = alloc.allocate(w), copy.allocate(w)
    assert x.status is y.status
    np.testing.assert_allclose(x.thrusts, y.thrusts, atol=1e-12)


def test_pickle_failed_allocator_keeps_the_failures(paper16):
    import pickle

    alloc = failed_allocator("lp", paper16, ["T1"], {"T3": 0.02})
    copy = pickle.loads(pickle.dumps(alloc))
    assert copy.layout.describe() == alloc.layout.describe()
    w = np.array([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    assert copy.allocate(w).fuel == pytest.approx(alloc.allocate(w).fuel, rel=1e-12)
    copy.set_failures()  # still switchable
    assert copy.allocate(w).thrusts[0] >= 0


def test_rate_window_is_in_force_and_limits_are_as_set(paper16):
    alloc = ta.allocator("lp", paper16, max_rate=0.01, dt=0.1)
    alloc.set_previous(np.full(paper16.n, 0.02))
    alloc.allocate(np.zeros(6))
    np.testing.assert_allclose(alloc.f_min, np.full(paper16.n, 0.019))
    np.testing.assert_allclose(alloc.f_max, np.full(paper16.n, 0.021))
    np.testing.assert_array_equal(alloc.limits[1], paper16.f_max)


# ---------------------------------------------------------------------- solvers
@pytest.mark.parametrize(
    ("backend", "kind"),
    [("simplex", "lp"), ("highs", "lp"), ("daqp", "qp"), ("qpsolvers:quadprog", "qp")],
)
def test_set_bounds_equals_a_fresh_preparation(backend, kind):
    """Prepared.set_bounds then solve: the answer of a problem prepared with those bounds."""
    from thrustalloc.solvers import LP, QP, get_backend

    rng = np.random.default_rng(8)
    n = 10
    A = rng.normal(size=(4, n))
    lb0, ub0 = np.zeros(n), np.ones(n)
    if kind == "lp":
        make = lambda lb, ub: LP(rng_c, A_eq=A, b_eq=np.zeros(4), lb=lb, ub=ub)  # noqa: E731
        rng_c = rng.uniform(0.5, 1.5, n)
    else:
        P = A.T @ A + 0.1 * np.eye(n)
        make = lambda lb, ub: QP(P, np.zeros(n), lb=lb, ub=ub)  # noqa: E731
    prepared = get_backend(backend).prepare(make(lb0, ub0))
    for _ in range(15):
        ub = rng.uniform(0.2, 1.0, n)
        lb = ub * rng.uniform(0, 0.5, n)
        k = rng.integers(0, n)
        lb[k] = ub[k]  # a fixed variable
        x = rng.uniform(lb, ub)
        prepared.set_bounds(lb, ub)
        if kind == "lp":
            a, b = (
                prepared.solve(b_eq=A @ x),
                get_backend(backend).prepare(make(lb, ub)).solve(b_eq=A @ x),
            )
            assert a.status is b.status
            assert a.objective == pytest.approx(b.objective, rel=1e-9)
        else:
            q = -2 * A.T @ (A @ x) + rng.normal(size=n)
            a, b = prepared.solve(q=q), get_backend(backend).prepare(make(lb, ub)).solve(q=q)
            np.testing.assert_allclose(a.x, b.x, atol=1e-7)
        assert np.all(a.x >= lb - 1e-9) and np.all(a.x <= ub + 1e-9)


def test_simplex_through_many_small_bound_changes(paper16):
    """One or two bounds changed per solve (failures, recoveries), 300 solves: the
    kernel answers every one from its warm basis (none from HiGHS), exactly (scipy HiGHS)."""
    from thrustalloc.solvers import LP, get_backend

    rng = np.random.default_rng(9)
    n, D = paper16.n, paper16.D
    lb, ub = np.zeros(n), np.full(n, 0.04)
    prepared = get_backend("simplex").prepare(
        LP(np.ones(n), A_eq=D, b_eq=np.zeros(6), lb=lb, ub=ub)
    )
    for _ in range(300):
        for i in rng.choice(n, size=int(rng.integers(1, 3)), replace=False):
            if rng.random() < 0.5:
                lb[i] = ub[i] = 0.0  # off
            else:
                ub[i] = rng.uniform(0.01, 0.04)
                lb[i] = rng.uniform(0, 0.3) * ub[i]
        prepared.set_bounds(lb, ub)
        b = D @ rng.uniform(lb, ub)
        sol = prepared.solve(b_eq=b)
        ref = linprog(np.ones(n), A_eq=D, b_eq=b, bounds=list(zip(lb, ub)), method="highs")
        assert ref.status == 0 and sol.status.value == "optimal"
        assert sol.objective == pytest.approx(ref.fun, rel=1e-9, abs=1e-15)
        assert np.all(sol.x >= lb - 1e-12) and np.all(sol.x <= ub + 1e-12)
    assert prepared.fallbacks == 0


@pytest.mark.parametrize("name", ["lp", "qp"])
@pytest.mark.parametrize("policy", ["nearest", "direction", "torque_first"])
def test_every_thruster_off(paper16, name, policy):
    """Nothing attainable but zero: a demand is saturated at zero thrust, zero is met."""
    alloc = ta.allocator(name, paper16, saturation=policy)
    alloc.set_limits(np.zeros(paper16.n), np.zeros(paper16.n))
    a = alloc.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    assert a.status is ta.Status.SATURATED
    assert np.all(a.thrusts == 0.0)
    b = alloc.allocate(np.zeros(6))
    assert b.status is ta.Status.OPTIMAL and np.all(b.thrusts == 0.0)
    # a huge demand too: out of reach, never scaled down to nothing
    assert alloc.allocate([1e9, 0, 0, 0, 0, 0]).status is ta.Status.SATURATED


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_an_off_thruster_is_judged_on_the_rated_scale(paper16, name):
    """A solver's 1e-34 N on a thruster switched off is round-off, not a limit breach."""
    alloc = ta.allocator(name, paper16)
    alloc.set_limits(*failure_limits(paper16, failed=["T1"], stuck={"T3": 0.02}))
    for w in ta.load_demands("paper-table1").wrenches[:4]:
        a = alloc.allocate(w)
        assert a.valid
        assert a.backend == alloc.backend and a.fallback_reason == ""  # the first backend
        assert a.thrusts[0] == 0.0 and a.thrusts[2] == 0.02

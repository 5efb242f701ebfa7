"""Failed-off and stuck-on thrusters: the reduced layout, the wrench offset, the wrapper."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators.failed import FailedAllocator, failed_allocator
from thrustalloc.failures import apply_failures

FAILED = ["T1", "T12"]
STUCK = {"T3": 0.02, "T10": 0.005}


def _feasible_demand(config: ta.ThrusterConfig, rng: np.random.Generator) -> np.ndarray:
    """A wrench the thrusters make with T1, T12 off and T3, T10 at their stuck thrust."""
    f = rng.uniform(0.0, 0.5 * config.f_max)
    f[config.index(FAILED)] = 0.0
    for name, thrust in STUCK.items():
        f[config.index(name)[0]] = thrust
    return config.D @ f


def test_layout_parts(paper16):
    lay = apply_failures(paper16, FAILED, STUCK)
    assert lay.any
    assert lay.failed_names == tuple(FAILED)
    assert lay.stuck == STUCK
    assert lay.working.n == paper16.n - 4
    assert set(lay.working.names) == set(paper16.names) - set(FAILED) - set(STUCK)
    # working order is config order
    assert list(lay.working_index) == sorted(lay.working_index)
    np.testing.assert_array_equal(paper16.D[:, lay.working_index], lay.working.D)
    # offset: sum of the stuck thrusters' columns times their thrust, column by column
    expected = np.zeros(6)
    for name, thrust in STUCK.items():
        i = paper16.names.index(name)
        expected += thrust * np.concatenate(
            [
                np.cross(paper16.positions[i] - paper16.com, paper16.directions[i]),
                paper16.directions[i],
            ]
        )
    np.testing.assert_allclose(lay.offset, expected, atol=1e-15)
    assert "T1" in lay.describe() and "T3 at 0.02 N" in lay.describe()


def test_expand_puts_every_thruster_in_place(paper16):
    lay = apply_failures(paper16, FAILED, STUCK)
    w = np.arange(1, lay.working.n + 1) * 1e-3
    full = lay.expand(w)
    assert full.shape == (paper16.n,)
    for name in FAILED:
        assert full[paper16.names.index(name)] == 0.0
    for name, thrust in STUCK.items():
        assert full[paper16.names.index(name)] == thrust
    for k, name in enumerate(lay.working.names):
        assert full[paper16.names.index(name)] == w[k]
    with pytest.raises(ta.OptionError, match=r"expected shape \(12,\)"):
        lay.expand(np.zeros(paper16.n))


def test_no_failures_is_the_layout_itself(paper16):
    lay = apply_failures(paper16)
    assert not lay.any
    assert lay.working is paper16
    np.testing.assert_array_equal(lay.offset, np.zeros(6))
    assert lay.describe() == "no failures"


@pytest.mark.parametrize("thrust", [-0.001, 0.0401, float("nan")])
def test_stuck_thrust_outside_range(paper16, thrust):
    with pytest.raises(ta.OptionError, match=r"'T3'.*f_max = 0.04\] N"):
        apply_failures(paper16, stuck={"T3": thrust})


def test_stuck_thrust_at_the_ends_is_allowed(paper16):
    lay = apply_failures(paper16, stuck={"T3": 0.0, "T4": 0.04})
    assert lay.stuck == {"T3": 0.0, "T4": 0.04}


def test_stuck_thrust_not_a_number(paper16):
    with pytest.raises(ta.OptionError, match="'T3': thrust: expected a number"):
        apply_failures(paper16, stuck={"T3": "a lot"})


def test_failed_and_stuck_at_once(paper16):
    with pytest.raises(ta.ConfigError, match="'T3'.*both failed off and stuck on"):
        apply_failures(paper16, failed=["T3"], stuck={"T3": 0.01})


def test_unknown_names_list_the_valid_ones(paper16):
    with pytest.raises(ta.ConfigError, match="'T99': unknown; valid names are T1, T2"):
        apply_failures(paper16, failed=["T99"])
    with pytest.raises(ta.ConfigError, match="'X': unknown; valid names are T1"):
        apply_failures(paper16, stuck={"X": 0.01})


def test_single_name_and_indices(paper16):
    assert apply_failures(paper16, "T2").failed_names == ("T2",)
    assert apply_failures(paper16, [0, 15]).failed_names == ("T1", "T16")


def test_nothing_left(paper16):
    with pytest.raises(ta.ConfigError, match="none is left"):
        apply_failures(paper16, failed=paper16.names[1:], stuck={"T1": 0.01})


def test_pinv_on_the_working_thrusters_reproduces_the_demand(paper16):
    """pinv of a rank-6 working set makes any wrench exactly: achieved == demand."""
    rng = np.random.default_rng(7)
    demand = _feasible_demand(paper16, rng)
    alloc = failed_allocator("pinv", paper16, FAILED, STUCK)
    assert isinstance(alloc, FailedAllocator) and alloc.name == "pinv"
    a = alloc.allocate(demand)
    assert a.config is paper16 and a.thrusts.shape == (paper16.n,)
    np.testing.assert_array_equal(a.requested, demand)
    np.testing.assert_allclose(a.achieved, demand, atol=1e-15)
    np.testing.assert_allclose(a.achieved, paper16.D @ a.thrusts, atol=0)
    # the working thrusts are the minimum-norm solution for the reduced demand
    lay = alloc.layout
    expected, *_ = np.linalg.lstsq(lay.working.D, demand - lay.offset, rcond=None)
    np.testing.assert_allclose(a.thrusts[lay.working_index], expected, atol=1e-15)
    for name, thrust in STUCK.items():
        assert a.thrusts[paper16.names.index(name)] == thrust
        assert paper16.names.index(name) in a.active  # a stuck thruster fires
    for name in FAILED:
        assert a.thrusts[paper16.names.index(name)] == 0.0
        assert paper16.names.index(name) not in a.active
    assert a.cdop == pytest.approx(ta.cdop(paper16, list(a.active)))


def test_wrapper_status_is_the_inner_one(paper16, table1):
    alloc = failed_allocator("pinv", paper16, FAILED, STUCK)
    inner = alloc.inner
    for _, w in table1:
        a = alloc.allocate(w)
        b = inner.allocate(w - alloc.layout.offset)
        assert a.status is b.status and a.message == b.message
        np.testing.assert_allclose(a.residual, b.residual, atol=1e-15)


def test_inner_for_another_layout_is_refused(paper16):
    lay = apply_failures(paper16, FAILED)
    with pytest.raises(ta.OptionError, match="layout.working"):
        FailedAllocator(lay, ta.allocator("pinv", paper16))


def _linprog_fuel(config: ta.ThrusterConfig, wrench: np.ndarray) -> float:
    res = linprog(
        np.ones(config.n),
        A_eq=config.D,
        b_eq=wrench,
        bounds=list(zip(config.f_min, config.f_max)),
        method="highs",
    )
    assert res.status == 0, res.message
    return float(res.fun)


@pytest.mark.parametrize("name", ta.available_allocators())
def test_stuck_compensation_meets_a_feasible_demand(paper16, name):
    """With T3, T10 stuck on and T1, T12 off, a demand the thrusters can make is met."""
    rng = np.random.default_rng(11)
    demand = _feasible_demand(paper16, rng)
    alloc = failed_allocator(name, paper16, FAILED, STUCK)
    a = alloc.allocate(demand)
    lay = alloc.layout
    for s, thrust in STUCK.items():
        assert a.thrusts[paper16.names.index(s)] == thrust
    for f in FAILED:
        assert a.thrusts[paper16.names.index(f)] == 0.0
    if name == "lp":
        assert a.status is ta.Status.OPTIMAL
        np.testing.assert_allclose(a.achieved, demand, atol=1e-9)
        assert np.all(a.thrusts >= paper16.f_min - 1e-12)
        assert np.all(a.thrusts <= paper16.f_max + 1e-12)
        # fuel minimum on the working thrusters, plus the stuck thrust (scipy HiGHS)
        expected = _linprog_fuel(lay.working, demand - lay.offset) + sum(STUCK.values())
        assert a.fuel == pytest.approx(expected, rel=1e-7)
    elif a.status is ta.Status.OPTIMAL:
        np.testing.assert_allclose(a.achieved, demand, atol=1e-6 * np.abs(demand).max())

"""PulseModulator: thrusts to on-times (no Basilisk; see tests/basilisk/test_basilisk.py)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thrustalloc import load_config
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.pulses import PULSE_MODES, PulseModulator

# Basilisk's own unit tests of its firing modules (test_thrFiringSchmitt.py and
# test_thrFiringRemainder.py, on-pulsing): 8 thrusters of 0.5 N, a 0.5 s period, a 0.2 s
# minimum on-time, so that the on-time in seconds equals the thrust in newtons. Their
# truth tables are written by hand, an independent source. Basilisk writes 0.55 s
# (1.1 x the period) for a saturated thruster; here the on-time stops at the period.
F_MAX = np.full(8, 0.5)
SCHMITT_COMMANDS = [
    [0.5, 0.05, 0.09, 0.11, 0.16, 0.18, 0.2, 0.49],
    [0.5, 0.05, 0.09, 0.11, 0.16, 0.18, 0.2, 0.11],
    [0.5, 0.05, 0.09, 0.11, 0.16, 0.18, 0.2, 0.11],
    [0.5, 0.05, 0.09, 0.11, 0.16, 0.18, 0.2, 0.01],
    [0.5, 0.05, 0.09, 0.11, 0.16, 0.18, 0.2, 0.11],
]
SCHMITT_TRUTH = [
    [0.5, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.49],
    [0.5, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.2],
    [0.5, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.2],
    [0.5, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.0],
    [0.5, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.0],
]
REMAINDER_COMMAND = [0.5, 0.05, 0.1, 0.15, 0.19, 0.0, 0.2, 0.49]
REMAINDER_TRUTH = [
    [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.49],
    [0.5, 0.0, 0.2, 0.3, 0.38, 0.0, 0.2, 0.49],
    [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.49],
    [0.5, 0.2, 0.2, 0.3, 0.38, 0.0, 0.2, 0.49],
    [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.49],
]


def test_schmitt_matches_basilisk_truth_table():
    pm = PulseModulator(F_MAX, 0.5, min_on_time=0.2, mode="schmitt", level_on=0.75, level_off=0.25)
    got = [pm.on_times(c) for c in SCHMITT_COMMANDS]
    np.testing.assert_allclose(got, SCHMITT_TRUTH, rtol=0, atol=1e-12)


def test_remainder_matches_basilisk_truth_table():
    pm = PulseModulator(F_MAX, 0.5, min_on_time=0.2, mode="remainder")
    got = [pm.on_times(REMAINDER_COMMAND) for _ in REMAINDER_TRUTH]
    np.testing.assert_allclose(got, REMAINDER_TRUTH, rtol=0, atol=1e-12)


def test_reset_forgets_state_as_basilisk_reset():
    pm = PulseModulator(F_MAX, 0.5, min_on_time=0.2, mode="remainder")
    for _ in range(3):
        pm.on_times(REMAINDER_COMMAND)
    assert pm.remainder.max() > 0
    pm.reset()
    assert np.all(pm.remainder == 0)
    np.testing.assert_allclose(pm.on_times(REMAINDER_COMMAND), REMAINDER_TRUTH[0], atol=1e-12)
    sm = PulseModulator(F_MAX, 0.5, min_on_time=0.2, mode="schmitt")
    sm.on_times(SCHMITT_COMMANDS[0])
    assert sm.firing[7]
    sm.reset()
    assert not sm.firing.any()
    assert sm.on_times(SCHMITT_COMMANDS[1])[7] == 0.0  # level 0.55: keeps "off" now


def test_plain_mode_formula_threshold_and_saturation():
    f_max = np.array([0.04, 0.04, 0.04, 0.04, 0.02, 0.0])
    pm = PulseModulator(f_max, 0.1, min_on_time=0.02, mode="plain")
    t = pm.on_times([0.004, 0.008, 0.03, 0.05, -0.01, 0.01])
    # 10 ms < 20 ms -> 0; exactly 20 ms fires; 75 ms; over f_max -> period;
    # a pull -> 0; a thruster with f_max = 0 never fires
    np.testing.assert_allclose(t, [0.0, 0.02, 0.075, 0.1, 0.0, 0.0], atol=1e-15)
    # plain mode keeps no state: same answer twice
    np.testing.assert_array_equal(t, pm.on_times([0.004, 0.008, 0.03, 0.05, -0.01, 0.01]))


def test_from_layout_per_thruster_minimum_on_time():
    config = load_config("paper16")
    t_min = np.linspace(0.0, 0.03, config.n)
    pm = PulseModulator(config.f_max, 0.1, min_on_time=t_min, mode="plain")
    thrusts = np.full(config.n, 0.2 * config.f_max)  # 20 ms for everyone
    t = pm.on_times(thrusts)
    np.testing.assert_allclose(t, np.where(t_min <= 0.02, 0.02, 0.0), atol=1e-15)
    np.testing.assert_allclose(pm.mean_thrusts(t), thrusts * (t_min <= 0.02))


@pytest.mark.parametrize("mode", PULSE_MODES)
def test_no_minimum_on_time_all_modes_are_proportional(mode):
    rng = np.random.default_rng(3)
    f_max = rng.uniform(0.01, 1.0, 7)
    pm = PulseModulator(f_max, 0.25, mode=mode)
    for _ in range(20):
        f = rng.uniform(-0.2, 1.2, 7) * f_max
        np.testing.assert_allclose(
            pm.on_times(f), np.clip(f / f_max, 0.0, 1.0) * 0.25, rtol=1e-14, atol=1e-16
        )


def test_remainder_buys_the_impulse_that_plain_drops():
    pm_plain = PulseModulator([0.04], 0.1, min_on_time=0.02, mode="plain")
    pm_rem = PulseModulator([0.04], 0.1, min_on_time=0.02, mode="remainder")
    steady = [0.005]  # 12.5 ms per period, below the 20 ms minimum
    plain = sum(pm_plain.on_times(steady)[0] for _ in range(80))
    rem = sum(pm_rem.on_times(steady)[0] for _ in range(80))
    assert plain == 0.0
    assert rem + pm_rem.remainder[0] == pytest.approx(80 * 0.0125, rel=1e-12)


thrust_rows = st.lists(
    st.lists(st.floats(-0.5, 1.5, allow_nan=False), min_size=4, max_size=4),
    min_size=1,
    max_size=40,
)


@settings(max_examples=60, deadline=None)
@given(
    rows=thrust_rows,
    period=st.floats(0.01, 2.0),
    frac=st.floats(0.0, 1.0),
    mode=st.sampled_from(PULSE_MODES),
)
def test_on_times_within_period_and_minimum(rows, period, frac, mode):
    f_max = np.array([0.04, 0.5, 1.0, 2.0])
    t_min = frac * period
    pm = PulseModulator(f_max, period, min_on_time=t_min, mode=mode)
    for row in rows:
        t = pm.on_times(np.array(row) * f_max)
        assert t.shape == (4,)
        assert np.all(t >= 0.0) and np.all(t <= period)
        assert np.all((t == 0.0) | (t >= t_min))


@settings(max_examples=60, deadline=None)
@given(rows=thrust_rows, frac=st.floats(0.01, 0.5))
def test_remainder_conserves_impulse_below_saturation(rows, frac):
    # thrusts up to half of f_max and a minimum on-time up to half the period: no
    # period saturates, so what is fired plus what is carried is what was asked
    f_max = np.array([0.04, 0.5, 1.0, 2.0])
    period = 0.1
    pm = PulseModulator(f_max, period, min_on_time=frac * period, mode="remainder")
    fired = np.zeros(4)
    asked = np.zeros(4)
    for row in rows:
        f = np.clip(np.array(row), 0.0, 0.5) * f_max
        fired += pm.on_times(f)
        asked += f / f_max * period
    carried = pm.remainder
    np.testing.assert_allclose(fired + carried, asked, rtol=1e-9, atol=1e-12)
    assert np.all(carried < frac * period)


@settings(max_examples=40, deadline=None)
@given(rows=thrust_rows, mode=st.sampled_from(PULSE_MODES))
def test_pickle_keeps_state(rows, mode):
    f_max = np.array([0.04, 0.5, 1.0, 2.0])
    pm = PulseModulator(f_max, 0.1, min_on_time=0.03, mode=mode)
    half = len(rows) // 2
    for row in rows[:half]:
        pm.on_times(np.array(row) * f_max)
    clone = pickle.loads(pickle.dumps(pm))
    for row in rows[half:]:
        f = np.array(row) * f_max
        np.testing.assert_array_equal(pm.on_times(f), clone.on_times(f))


def test_on_times_returns_a_new_array_each_call():
    pm = PulseModulator([1.0, 1.0], 1.0, mode="plain")
    a = pm.on_times([0.5, 0.5])
    b = pm.on_times([0.25, 0.25])
    assert a is not b
    np.testing.assert_array_equal(a, [0.5, 0.5])


def test_properties_are_read_only():
    pm = PulseModulator([1.0, 2.0], 1.0, min_on_time=0.1)
    with pytest.raises(ValueError, match="read-only"):
        pm.f_max[0] = 3.0
    with pytest.raises(ValueError, match="read-only"):
        pm.min_on_time[0] = 3.0
    pm.firing[0] = True  # a copy
    assert not pm.firing[0]
    assert "mode='schmitt'" in repr(pm) and "level_on=0.75" in repr(pm)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_on_time": 0.2}, "longer than the period"),
        ({"min_on_time": -0.01}, ">= 0"),
        ({"min_on_time": [0.01, 0.02, 0.03]}, "shape"),
        ({"min_on_time": float("nan")}, "finite"),
        ({"level_on": 0.2, "level_off": 0.5}, "level_off <= level_on"),
        ({"level_on": 1.5}, "level_on <= 1"),
        ({"level_off": -0.1}, "0 <= level_off"),
        ({"mode": "pwm"}, "'schmitt', 'remainder', 'plain'"),
        ({"period": -0.1}, "period: expected a time > 0"),
        ({"period": 0.0}, "period: expected a time > 0"),
        ({"period": float("inf")}, "period: must be a finite number"),
        ({"f_max": 0.04}, r"shape \(n,\)"),
        ({"f_max": [0.04, -1.0]}, ">= 0 N"),
        ({"f_max": [[0.04, 0.04]]}, r"shape \(n,\)"),
        ({"f_max": ["a", "b"]}, "expected a number"),
    ],
)
def test_bad_options_raise_one_line(kwargs, match):
    args = {"f_max": [0.04, 0.04], "period": 0.1, **kwargs}
    f_max, period = args.pop("f_max"), args.pop("period")
    with pytest.raises(OptionError, match=match) as info:
        PulseModulator(f_max, period, **args)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ThrustAllocError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("thrusts", "match"),
    [
        ([0.01], r"expected shape \(2,\)"),
        ([0.01, float("nan")], "finite"),
        ([[0.1, 0.1]], "shape"),
    ],
)
def test_bad_thrusts_raise(thrusts, match):
    pm = PulseModulator([0.04, 0.04], 0.1, min_on_time=0.01, mode="remainder")
    with pytest.raises(OptionError, match=match):
        pm.on_times(thrusts)
    # a refused call leaves the state alone
    assert np.all(pm.remainder == 0)


@pytest.mark.parametrize("mode", PULSE_MODES)
def test_subnormal_minimum_on_time_does_not_overflow(mode):
    # t / min_on_time is only formed below the minimum (warnings are errors here)
    pm = PulseModulator([0.04, 0.5, 1.0, 2.0], 1.0, min_on_time=5e-324, mode=mode)
    np.testing.assert_array_equal(pm.on_times([0.0, 1e-330, 0.0, 2.0]), [0.0, 0.0, 0.0, 1.0])


def test_threads_sharing_one_modulator_keep_the_impulse():
    # every call updates the remainders whole: nothing asked is lost or counted twice
    from concurrent.futures import ThreadPoolExecutor

    f_max = np.full(6, 0.04)
    pm = PulseModulator(f_max, 0.1, min_on_time=0.03, mode="remainder")
    rng = np.random.default_rng(11)
    rows = rng.uniform(0.0, 0.5, (800, 6)) * f_max  # no period saturates

    with ThreadPoolExecutor(max_workers=4) as pool:
        fired = sum(pool.map(pm.on_times, rows))
    asked = (rows / f_max * 0.1).sum(axis=0)
    np.testing.assert_allclose(fired + pm.remainder, asked, rtol=1e-9)
    clone = pickle.loads(pickle.dumps(pm))
    np.testing.assert_array_equal(clone.remainder, pm.remainder)

"""The closed loop with an allocator that times the valves itself (``onoff``)."""

from __future__ import annotations

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.sim import default_scenario, run, simulate
from thrustalloc.sim.valves import with_control_period


def test_one_period_gives_each_thruster_its_on_time_impulse():
    """The plant fires f_max for the on-time, not the period-average thrust for the period."""
    sc = default_scenario(duration=0.1)
    alloc = ta.allocator("onoff", sc.layout, period=0.1, min_on_time=0.02)
    r = run(sc, alloc)
    rec = r.record
    # the same demand through a fresh allocator: the answer the loop got
    a = ta.allocator("onoff", sc.layout, period=0.1, min_on_time=0.02).allocate(rec.wrench[0])
    assert a.status is ta.Status.OPTIMAL and np.count_nonzero(a.on_times) > 0
    expected = a.on_times * sc.layout.f_max
    np.testing.assert_allclose(rec.impulse[0], expected, rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(rec.on_times[0], a.on_times)
    assert r.fuel_Ns == pytest.approx(expected.sum(), rel=1e-12)


def test_valve_timing_differs_from_the_average_thrust_and_bypasses_the_modulator():
    """Over a short run: impulse = on-times x f_max each period; the attitude it makes
    is that of pulses at full thrust, not of the period-average thrust."""
    sc = default_scenario(duration=2.0, pulses={"mode": "plain", "min_on_time": 0.05})
    (r,) = simulate(sc, ["onoff"])
    rec, fr = r.record, sc.layout.f_max
    np.testing.assert_allclose(rec.impulse, rec.on_times * fr, rtol=1e-12, atol=1e-18)
    t = rec.on_times
    # the allocator's own minimum on-time (20 ms), not the modulator's 50 ms
    assert np.any((t > 0) & (t < 0.05)) and np.all((t == 0) | (t >= 0.02 * (1 - 1e-12)))
    np.testing.assert_allclose(rec.thrusts, t * fr / sc.control_period, rtol=1e-12, atol=1e-18)


def test_period_defaults_to_the_control_period():
    sc = default_scenario(duration=1.0, control_period=0.05, dynamics_step=0.001)
    (r,) = simulate(sc, ["onoff"], options={"onoff": {"min_on_time": 0.01}})
    assert r.statuses["optimal"] == sc.steps
    assert r.record.on_times.max() <= 0.05
    opts = with_control_period(["onoff", "lp"], {"onoff": {}, "lp": {}}, 0.05)
    assert opts == {"onoff": {"period": 0.05}, "lp": {}}


def test_a_period_other_than_the_control_period_is_refused():
    sc = default_scenario(duration=1.0, control_period=0.05, dynamics_step=0.001)
    one_line = r"onoff: period 0\.1 s differs from the scenario's control period 0\.05 s"
    with pytest.raises(ta.OptionError, match=one_line):
        simulate(sc, ["onoff"], options={"onoff": {"period": 0.1, "min_on_time": 0.01}})
    with pytest.raises(ta.OptionError, match=one_line):
        run(sc, ta.allocator("onoff", sc.layout, period=0.1, min_on_time=0.01))
    with pytest.raises(ta.OptionError, match=one_line):
        ta.sim.campaign(sc, ["onoff"], runs=1, options={"onoff": {"period": 0.1}})


def test_continuous_allocators_keep_no_on_times():
    (r,) = simulate(default_scenario(duration=0.5), ["lp"])
    assert r.record.on_times is None


def test_examples_run():
    import doctest

    import thrustalloc.sim.valves as valves

    result = doctest.testmod(valves, verbose=False)
    assert result.attempted > 0 and result.failed == 0, result

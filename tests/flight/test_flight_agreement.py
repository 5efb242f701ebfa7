"""The C allocator against the library's lp allocator, row by row, on three layouts.

Every row: the same status; on optimal and saturated rows the fuel within 1e-12
relative; thrusts inside the limits in force to LIMIT_RTOL, an optimal wrench met to
the verdict's tolerance, f_min on failed. Demands attainable, out of reach, huge, zero,
along random directions and single-thruster vertices; with the layout's limits, random
per-cycle limits (failed, stuck, keep-out thrusters) and a rate limit. ``ROWS`` demands
per case (10^4 under THRUSTALLOC_LONG=1).
"""

from __future__ import annotations

import numpy as np
import pytest
from flight_cases import LAYOUTS, ROWS, compare, demands, layout, needs_cc, random_limits

import thrustalloc as ta
from thrustalloc.errors import DemandError
from thrustalloc.flight import FlightAllocator

pytestmark = needs_cc


@pytest.fixture(scope="module", params=LAYOUTS)
def config(request):
    return layout(request.param)


def _report(problems: list[str]) -> str:
    return f"{len(problems)} mismatches, first: " + "; ".join(problems[:5])


def test_the_layout_limits_agree_on_every_row(config):
    rng = np.random.default_rng(config.n)
    W, kinds = demands(config, ROWS, rng)
    fa, lp = FlightAllocator(config), ta.allocator("lp", config)
    problems, same_vertex = compare(fa, lp, W, kinds)
    assert not problems, _report(problems)
    # the same method from a start of the start table: the library's vertex on nearly all
    assert same_vertex >= 0.99 * len(W)
    assert {"optimal", "saturated"} <= {fa.allocate(w).status.value for w in W[:50]}


def test_random_per_cycle_limits_agree_on_every_row(config):
    rng = np.random.default_rng(config.n + 1)
    fa, lp = FlightAllocator(config), ta.allocator("lp", config)
    draws = {}

    def limits(i):
        draws[i] = random_limits(config, rng)
        return draws[i]

    W = np.empty((ROWS, 6))
    kinds = []
    for start in range(0, ROWS, 25):  # demands drawn for the limits of their block
        lo, hi = draws.setdefault(start, random_limits(config, rng))
        w, k = demands(config, min(25, ROWS - start), rng, lo, hi)
        W[start : start + len(w)] = w
        kinds += k
    problems, _ = compare(fa, lp, W, kinds, limits=lambda i: draws[i])
    assert not problems, _report(problems)
    f_min, f_max = fa.limits
    assert np.array_equal(f_min, lp.limits[0]) and np.array_equal(f_max, lp.limits[1])


def test_a_rate_limit_agrees_on_every_row(config):
    rng = np.random.default_rng(config.n + 2)
    options = {"max_rate": 0.2 * float(config.f_max.min()), "dt": 0.1}
    fa = FlightAllocator(config, **options)
    lp = ta.allocator("lp", config, **options)
    # a walk of attainable demands with jumps (the window then keeps the demand out of reach)
    F = 0.3 * config.f_max
    W = np.empty((ROWS, 6))
    for i in range(ROWS):
        F = np.clip(F + rng.normal(0, 0.01, config.n) * config.f_max, 0, config.f_max)
        W[i] = config.D @ F * (rng.uniform(1.5, 4) if rng.random() < 0.05 else 1.0)
    problems, same_vertex = compare(
        fa, lp, W, limits=lambda _i: random_limits(config, rng), every=200
    )
    assert not problems, _report(problems)
    assert same_vertex >= 0.99 * len(W)
    # the window moved the limits in force off the limits set
    assert not np.array_equal(fa.f_max, fa.limits[1])
    assert np.array_equal(fa.f_max, lp.f_max) and np.array_equal(fa.f_min, lp.f_min)


@pytest.mark.parametrize(
    "wrench",
    [
        [np.nan, 0, 0, 0, 0, 0],
        [0, 0, 0, np.inf, 0, 0],
        [0, -np.inf, 0, 0, 0, 0],
        [np.nan] * 6,
        [1e308, -1e308, np.inf, 0, 0, np.nan],
    ],
)
def test_nan_and_inf_give_failed_with_f_min_in_c(config, wrench):
    fa = FlightAllocator(config)
    fa.set_limits(f_min={config.names[0]: 0.5 * config.f_max[0]})
    status, thrusts, iterations = fa.allocate_raw(wrench)
    assert status.value == "failed"
    assert np.array_equal(thrusts, fa.f_min) and thrusts[0] == 0.5 * config.f_max[0]
    assert iterations == 0
    # from Python, as the library: the demand is refused at once
    with pytest.raises(DemandError, match="not finite"):
        fa.allocate(wrench)
    with pytest.raises(DemandError, match="not finite"):
        ta.allocator("lp", config).allocate(wrench)
    # and the state is unharmed: the next demand is answered as the library does
    w = config.D @ (0.3 * config.f_max)
    assert fa.allocate(w).status.value == "optimal"

"""The start-basis tables of the flight code: each basis optimal where it is listed.

Checked against scipy's HiGHS ``linprog`` set up from the layout alone: for a demand made
from a basis of the table (basic thrusts strictly inside their bounds, the others at the
bounds the table lists), HiGHS' least fuel is the fuel of that vertex (to HiGHS' own
tolerance: the tie-break of the fuel weights lies below it). And the C code
settles such a demand from the table with no pivot, after a call that left another basis.
"""

from __future__ import annotations

import numpy as np
import pytest
from flight_cases import layout, needs_cc
from scipy.optimize import linprog

from thrustalloc.flight import FlightAllocator
from thrustalloc.flight.generate import flight_data
from thrustalloc.flight.starts import START_PER_PATTERN, START_SAMPLES, orthant

pytestmark = needs_cc


def _table_vertex(data, e: int, rng: np.random.Generator) -> np.ndarray:
    """Scaled thrusts at basis ``e`` of the exact LP's table: basic ones drawn inside."""
    cfg = data.config
    n = cfg.n
    lb, ub = np.array(cfg.f_min) / cfg.f_max, np.ones(n)
    t = data.tables
    basis = t["START_BASIS0"][6 * e : 6 * e + 6]
    up = t["START_UP0"][t["START_UPAT0"][e] : t["START_UPAT0"][e + 1]]
    u = lb.copy()
    u[up] = ub[up]
    u[basis] = lb[basis] + rng.uniform(0.2, 0.8, 6) * (ub[basis] - lb[basis])
    return u


@pytest.mark.parametrize("name", ["paper16", "random28"])
def test_every_basis_of_the_table_is_the_optimum_highs_finds(name):
    cfg = layout(name)
    data = flight_data(cfg)
    t = data.tables
    entries = len(t["START_UPAT0"]) - 1
    assert entries > 20 and len(t["START_AT0"]) == 65
    rng = np.random.default_rng(3)
    cost = data.arrays["C0"] / cfg.f_max  # the exact LP's cost per newton (tie-broken)
    for e in range(entries):
        u = _table_vertex(data, e, rng)
        F = u * cfg.f_max
        w = cfg.D @ F
        lp = linprog(cost, A_eq=cfg.D, b_eq=w, bounds=list(zip(cfg.f_min, cfg.f_max)))
        assert lp.status == 0
        assert abs(lp.fun - cost @ F) <= 1e-9 * abs(lp.fun), (e, lp.fun, cost @ F)


@pytest.mark.parametrize("name", ["paper16", "random28"])
def test_a_demand_of_a_listed_basis_is_settled_with_no_pivot(name):
    cfg = layout(name)
    data = flight_data(cfg)
    t = data.tables
    fa = FlightAllocator(cfg)
    rng = np.random.default_rng(4)
    at = t["START_AT0"]
    checked = 0
    for key in range(64):
        for e in t["START_LIST0"][at[key] : at[key + 1]][:4]:
            u = _table_vertex(data, int(e), rng)
            w = cfg.D @ (u * cfg.f_max)
            if orthant(data.arrays["RS"] * w) != key:
                continue  # the vertex drawn lies in another pattern
            fa.allocate(-w)  # leaves another basis behind
            a = fa.allocate(w)
            assert a.status.value == "optimal"
            assert a.iterations == 0, (key, e)
            assert np.abs(a.thrusts - u * cfg.f_max).max() <= 1e-9 * cfg.f_max.max()
            checked += 1
    assert checked >= 20


def test_the_page_states_the_table_the_generator_makes():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[2] / "docs" / "guide" / "flight.md").read_text()
    assert f"for {START_SAMPLES:,} demands drawn" in page
    assert f"the {START_PER_PATTERN[0]} bases most often optimal there" in page
    assert (
        START_PER_PATTERN[1:] == (0, 0)
        and "The two\nelastic LPs (out of reach) have no table" in page
    )

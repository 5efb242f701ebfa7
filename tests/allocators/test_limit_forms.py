"""The common forms of ``set_limits`` arguments answer as every other form does.

Arrays of float64 and ``dict`` of Python floats by name take a short path; lists, other
dtypes, NumPy scalars and mappings by index take the full one. Both must give the same
limits and the same error for the same values.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.allocators.limits import limit_tables, parse_limits


def _parse(cfg: ta.ThrusterConfig, f_min, f_max, current):
    lookup, rated = limit_tables(cfg)
    try:
        return parse_limits(cfg, f_min, f_max, *current, lookup=lookup, rated=rated)
    except ta.OptionError as exc:
        return str(exc)


def _slow(value):
    """The same values in a form the short path does not take."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return MappingProxyType({k: np.float64(v) for k, v in value.items()})
    return value


def _cases(cfg: ta.ThrusterConfig, rng: np.random.Generator):
    n = cfg.n
    special = [0.0, -1e-3, np.nan, np.inf, 0.05, 0.04 * (1 + 2e-9), 0.04]
    for _ in range(300):
        kind = rng.integers(3)
        if kind == 0:  # arrays, sometimes with a bad entry
            value = cfg.f_max * rng.uniform(0.0, 1.0, n)
            if rng.random() < 0.4:
                value[rng.integers(n)] = rng.choice(special)
        elif kind == 1:  # a few thrusters by name
            names = rng.choice(cfg.names, size=rng.integers(0, 4), replace=False)
            value = {str(k): float(rng.choice([*special, 0.01, 0.02])) for k in names}
        else:
            value = None
        yield value, rng.random() < 0.5


def test_short_and_full_paths_agree(paper16):
    rng = np.random.default_rng(3)
    current = (np.asarray(paper16.f_min), np.asarray(paper16.f_max) * 0.9)
    seen = {"ok": 0, "error": 0}
    for value, as_min in _cases(paper16, rng):
        f_min, f_max = (value, None) if as_min else (None, value)
        fast = _parse(paper16, f_min, f_max, current)
        slow = _parse(paper16, _slow(f_min), _slow(f_max), current)
        if isinstance(slow, str):
            assert fast == slow
            seen["error"] += 1
        else:
            assert not isinstance(fast, str), fast
            for a, b in zip(fast, slow):
                np.testing.assert_array_equal(a, b)
            seen["ok"] += 1
    assert seen["ok"] > 50 and seen["error"] > 50


def test_the_limits_are_a_copy_of_the_callers_array(paper16):
    lp = ta.allocator("lp", paper16)
    mine = np.asarray(paper16.f_max) * 0.5
    lp.set_limits(f_max=mine)
    mine[:] = 0.0
    np.testing.assert_array_equal(lp.limits.f_max, paper16.f_max * 0.5)
    with pytest.raises(ValueError):
        lp.limits.f_max.setflags(write=True)


@pytest.mark.parametrize("policy", ["nearest", "direction"])
def test_derates_and_off_thrusters_answer_as_highs(paper16, policy):
    """Limits changed every call: the compiled path against HiGHS on fuel and status."""
    rng = np.random.default_rng(5)
    lp = ta.allocator("lp", paper16, saturation=policy)
    ref = ta.allocator("lp", paper16, backend="highs", saturation=policy)
    for k in range(120):
        if k % 3 == 0:
            f_max = paper16.f_max * rng.uniform(0.5, 1.0, paper16.n)
            change = (None, f_max)
        else:
            name = paper16.names[k % paper16.n]
            change = ({name: 0.0}, {name: 0.0 if k % 2 else 0.04})
        lp.set_limits(*change)
        ref.set_limits(*change)
        w = paper16.D @ (rng.uniform(0, 0.6, paper16.n) * paper16.f_max)
        w *= 5.0 if k % 7 == 0 else 1.0
        a, b = lp.allocate(w), ref.allocate(w)
        assert a.status is b.status, k
        assert a.fuel == pytest.approx(b.fuel, abs=1e-9), k
        f_min, f_max = lp.in_force
        fixed = f_min == f_max
        np.testing.assert_array_equal(a.thrusts[fixed], f_min[fixed])  # exactly
        assert np.all(a.thrusts >= f_min - 1e-12) and np.all(a.thrusts <= f_max + 1e-12)


def test_one_compiled_push_equals_the_problems_own_set_bounds(paper16):
    """ElasticChain.set_bounds (and its entry) leaves the state set_bounds and
    set_check_bounds leave, problem by problem."""
    rng = np.random.default_rng(9)
    f_min = np.frombuffer((paper16.f_max * rng.uniform(0, 0.3, paper16.n)).tobytes())
    f_max = np.frombuffer((paper16.f_max * rng.uniform(0.5, 1.0, paper16.n)).tobytes())
    lo, hi = f_min - 1e-11, f_max + 1e-11
    chains = [ta.allocator("lp", paper16)._chain0 for _ in range(3)]
    one, entry, parts = chains
    one.set_bounds(f_min, f_max, lo, hi)
    entry.bounds_call()(f_min, f_max, lo, hi)
    scale = np.asarray(paper16.f_max)
    for p in parts.parts:
        p.set_bounds(f_min / scale, f_max / scale)
    parts.set_check_bounds(lo, hi, f_min, f_max)
    assert one._FB.tobytes() == parts._FB.tobytes() == entry._FB.tobytes()
    assert not np.array_equal(one._FB, ta.allocator("lp", paper16)._chain0._FB)

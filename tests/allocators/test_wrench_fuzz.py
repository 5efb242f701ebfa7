"""Fuzzed wrench inputs: a real, finite array of six numbers is answered, all else refused.

An independent oracle decides from the input alone whether it is a valid wrench; the
allocator must agree: a valid one is answered with ``requested`` equal to its float64
values, an invalid one raises :class:`~thrustalloc.DemandError` (a one-line message
about the wrench, of bounded length), never another exception.
"""

from __future__ import annotations

import array
import math
import os
import warnings
from decimal import Decimal
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import thrustalloc as ta

LONG = os.environ.get("THRUSTALLOC_LONG", "") not in ("", "0")
PROFILE = settings(
    max_examples=3000 if LONG else 150,
    derandomize=True,
    database=None,
    deadline=None,
    # the allocators come from a module-scoped fixture: not reset between examples
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

#: An error message quotes values only up to a short length.
MAX_MESSAGE = 400


def _element_ok(v: Any) -> bool:
    """A real, finite number that is not a bool (the oracle, per element)."""
    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, (int, np.integer)):
        return abs(int(v)) <= 1.7976931348623157e308
    if isinstance(v, (float, np.floating)):
        return math.isfinite(float(v))
    return False


def oracle(w: Any) -> bool:
    """Whether ``w`` is a valid wrench: a real, finite array of six numbers."""
    if isinstance(w, np.ndarray):
        if isinstance(w, np.ma.MaskedArray) and np.ma.getmaskarray(w).any():
            return False
        if w.dtype.kind not in "fiu" or w.shape != (6,):
            return False
        with np.errstate(over="ignore"):
            return bool(np.all(np.isfinite(np.asarray(w).astype(np.float64))))
    if isinstance(w, (list, tuple, range, array.array)):
        return len(w) == 6 and all(_element_ok(v) for v in w)
    return False


def expected_values(w: Any) -> np.ndarray:
    if isinstance(w, (list, tuple, range, array.array)):
        return np.array([float(v) for v in w])
    return np.asarray(w).astype(np.float64)


# ------------------------------------------------------------------------------ strategies
elements = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.integers(-(2**1100), 2**1100),
    st.integers(-1000, 1000),
    st.booleans(),
    st.text(max_size=3),
    st.binary(max_size=3),
    st.none(),
    st.complex_numbers(max_magnitude=10),
    st.fractions(max_denominator=7),
    st.decimals(allow_nan=False, places=2, min_value=-10, max_value=10),
    st.sampled_from([np.float32(1.5), np.int8(3), np.uint64(2**63), np.bool_(True)]),
    st.builds(lambda: [1.0, 2.0]),  # a nested list: ragged
)
lists = st.lists(elements, min_size=0, max_size=8)
mostly_valid_lists = st.lists(
    st.one_of(st.floats(-1e300, 1e300), st.integers(-(10**300), 10**300)), min_size=6, max_size=6
)
dtypes = st.sampled_from(
    [
        np.float64,
        np.float32,
        np.float16,
        np.longdouble,
        np.int8,
        np.int64,
        np.uint16,
        np.uint64,
        np.bool_,
        np.complex128,
        np.dtype(">f8"),
        np.dtype("U3"),
        np.dtype("S3"),
        np.dtype("datetime64[s]"),
        np.dtype("timedelta64[s]"),
        object,
    ]
)
arrays = dtypes.flatmap(
    lambda dt: hnp.arrays(
        dt,
        st.sampled_from([(6,), (6,), (6,), (5,), (7,), (1, 6), (6, 1), (), (0,)]),
        elements=None if np.dtype(dt).kind != "O" else elements,
    )
)


@st.composite
def masked(draw: st.DrawFn) -> np.ma.MaskedArray:
    data = draw(hnp.arrays(np.float64, (6,), elements=st.floats(-10, 10)))
    mask = draw(hnp.arrays(np.bool_, (6,)))
    return np.ma.masked_array(data, mask=mask)


others = st.sampled_from(
    [
        lambda: None,
        lambda: "1 2 3 4 5 6",
        lambda: b"\x00" * 48,
        lambda: bytearray(48),
        lambda: {"Tx": 1.0},
        lambda: {1.0, 2.0, 3.0, 4.0, 5.0, 6.0},
        lambda: 1.0,
        lambda: 7,
        lambda: True,
        lambda: range(6),
        lambda: array.array("d", [1.0] * 6),
        lambda: Fraction(1, 3),
        lambda: Decimal("1.5"),
        lambda: (x for x in range(6)),
    ]
).map(lambda make: make())
wrenches = st.one_of(lists, mostly_valid_lists, arrays, masked(), others)


# ------------------------------------------------------------------------------ the tests
@pytest.fixture(scope="module")
def allocators(paper16: ta.ThrusterConfig) -> list[ta.Allocator]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [ta.allocator(name, paper16) for name in ta.available_allocators()]


@PROFILE
@given(w=wrenches)
def test_every_input_is_answered_or_refused_with_a_demand_error(
    allocators: list[ta.Allocator], w: Any
) -> None:
    valid = oracle(w)
    for alloc in allocators:
        try:
            a = alloc.allocate(w)
        except ta.DemandError as exc:
            assert not valid, f"{alloc.name} refused a valid wrench {w!r}: {exc}"
            msg = str(exc)
            assert msg.startswith("wrench") and "\n" not in msg, msg
            assert len(msg) <= MAX_MESSAGE, f"message of {len(msg)} characters"
            continue
        assert valid, f"{alloc.name} answered an invalid wrench {w!r:.200}: {a.status}"
        np.testing.assert_array_equal(a.requested, expected_values(w))
        assert a.requested.dtype == np.float64


@pytest.mark.parametrize(
    ("w", "valid"),
    [
        ([0, 0, 0, 2**1023, 0, 0], True),
        ([0, 0, 0, 2**1024, 0, 0], False),
        (np.array([0, 0, 0, 1, 0, 0], dtype=np.dtype(">f8")), True),
        # beyond float64 where long double is wider (x86), valid where it is float64
        (np.full(6, np.finfo(np.longdouble).max), np.finfo(np.longdouble).bits == 64),
        (np.arange(6, dtype=np.uint64) * np.uint64(2**62), True),
        (np.ma.masked_array(np.ones(6), mask=False), True),
        (np.array(["1"] * 6), False),
        (np.ones(6, dtype="datetime64[s]"), False),
        ([np.float32(1.0)] * 6, True),
        ([np.bool_(True)] * 6, False),
        ([1.0, 2.0, 3.0, 4.0, 5.0, 6.0 + 0j], False),
        ([Fraction(1, 2)] * 6, False),
        (np.zeros(12)[::2], True),
    ],
)
def test_edge_inputs_follow_the_oracle(
    allocators: list[ta.Allocator], w: Any, valid: bool
) -> None:
    assert oracle(w) is bool(valid)
    for alloc in allocators:
        if valid:
            np.testing.assert_array_equal(alloc.allocate(w).requested, expected_values(w))
        else:
            with pytest.raises(ta.DemandError, match=r"^wrench: expected shape \(6,\)"):
                alloc.allocate(w)


def test_allocate_many_refuses_bad_rows_with_a_demand_error(
    allocators: list[ta.Allocator],
) -> None:
    for alloc in allocators:
        for bad in (
            "abc",
            [[1.0, 2.0]],
            [[np.nan] * 6],
            [[1.0] * 6, [1.0] * 5],
            np.ones((2, 6), complex),
        ):
            many = pytest.warns(DeprecationWarning, match="allocate_batch")
            with pytest.raises(ta.DemandError, match=r"^wrenches: .*expected shape"), many:
                alloc.allocate_many(bad)
        with pytest.warns(DeprecationWarning, match="allocate_batch"):
            assert len(alloc.allocate_many(np.zeros((3, 6)))) == 3

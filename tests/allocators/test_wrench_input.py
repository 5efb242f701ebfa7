"""A wrench is six real finite numbers; anything else is refused, nothing reinterpreted."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

import thrustalloc as ta

BAD = {
    "string": "123456",
    "bytes": b"\x00\x01\x02\x03\x04\x05",
    "numeric strings": ["1", "2", "3", "4", "5", "6"],
    "a string among numbers": [1.0, 2.0, 3.0, 4.0, 5.0, "6"],
    "ragged": [1.0, 2.0, [3.0, 4.0], 5.0, 6.0, 7.0],
    "nested": [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
    "object array": np.array([1.0, 2.0, None, 4.0, 5.0, 6.0], dtype=object),
    "fractions": [Fraction(1, 3)] * 6,
    "complex": np.array([1, 2, 3, 4, 5, 6], dtype=complex),
    "complex in a list": [1.0, 2.0, 3.0, 4.0, 5.0, 1j],
    "masked entry": np.ma.masked_array(np.ones(6), mask=[0, 0, 1, 0, 0, 0]),
    "booleans": np.ones(6, dtype=bool),
    "a boolean among numbers": [0.0, 0.0, 0.0, True, 0.0, 0.0],
    "int beyond float": [10**400, 0, 0, 0, 0, 0],
    "long double beyond float": np.full(6, np.longdouble("1e400")),
    "nan": [0.0, 0.0, 0.0, float("nan"), 0.0, 0.0],
    "inf": [0.0, 0.0, 0.0, float("inf"), 0.0, 0.0],
    "five numbers": [0.0] * 5,
    "seven numbers": np.zeros(7),
    "a row matrix": np.zeros((1, 6)),
    "a scalar": 3.0,
    "None": None,
    "a dict": {"Fx": 1.0},
    "a generator": (float(i) for i in range(6)),
}


@pytest.mark.parametrize("name", ["pinv", "lp", "qp", "nullspace"])
@pytest.mark.parametrize("what", list(BAD))
def test_anything_but_six_real_finite_numbers_raises_demand_error(paper16, name, what):
    alloc = ta.allocator(name, paper16)
    with pytest.raises(ta.DemandError, match=r"^wrench: expected shape \(6,\)") as info:
        alloc.allocate(BAD[what])
    message = str(info.value)
    assert "expected shape (6,)" in message and "found" in message
    assert "\n" not in message and len(message) < 300


def test_the_message_says_what_was_found(paper16):
    check = paper16.check_wrench
    cases = {
        "booleans": "booleans",
        "a boolean among numbers": "boolean",
        "complex": "complex",
        "masked entry": "masked",
        "int beyond float": "beyond the float range",
        "ragged": "position 3",
        "nan": "not finite",
        "five numbers": r"shape \(5,\)",
        "string": "str",
        "bytes": "bytes",
        "fractions": "Fraction",
    }
    for what, found in cases.items():
        with pytest.raises(ta.DemandError, match=found):
            check(BAD[what])


@pytest.mark.parametrize(
    "good",
    [
        [0.001, 0.002, 0.0, 0.01, 0.0, 0.0],
        (0, 0, 0, 0, 0, 0),
        np.arange(6),
        np.arange(6, dtype=np.uint8),
        np.ones(6, dtype=np.float32) * 0.01,
        np.ma.masked_array(np.full(6, 0.01)),  # nothing masked
        [np.float32(0.01)] * 6,
        range(6),
        np.array([1e308, -1e308, 0, 0, 0, 1e-320]),
    ],
)
def test_real_numbers_in_any_container_are_taken_as_they_are(paper16, good):
    w = paper16.check_wrench(good)
    assert w.dtype == np.float64 and w.shape == (6,)
    np.testing.assert_array_equal(w, np.asarray(good, dtype=float))
    with pytest.raises(ValueError, match="WRITEABLE"):
        w.setflags(write=True)


def test_the_caller_s_array_is_copied_not_kept(paper16):
    mine = np.array([0.001, 0.002, 0.0, 0.01, 0.0, 0.0])
    result = ta.allocator("lp", paper16).allocate(mine)
    mine[3] = 99.0
    assert result.requested[3] == 0.01


def test_allocate_many_checks_every_row(paper16):
    lp = ta.allocator("lp", paper16)
    many = pytest.warns(DeprecationWarning, match="allocate_batch")
    with pytest.raises(ta.DemandError, match="row 2"), many:
        lp.allocate_many([[0.0] * 6, [0.0] * 5])
    many = pytest.warns(DeprecationWarning, match="allocate_batch")
    with pytest.raises(ta.DemandError, match="row 2.*boolean"), many:
        lp.allocate_many([[0] * 6, [True] * 6])
    many = pytest.warns(DeprecationWarning, match="allocate_batch")
    with pytest.raises(ta.DemandError, match="str"), many:
        lp.allocate_many("abcdef")
    many = pytest.warns(DeprecationWarning, match="allocate_batch")
    with pytest.raises(ta.DemandError, match=r"\(3, 5\)"), many:
        lp.allocate_many(np.zeros((3, 5)))
    with pytest.warns(DeprecationWarning, match="allocate_many is deprecated"):
        rows = lp.allocate_many(np.zeros((2, 6)))
    batch = lp.allocate_batch(np.zeros((2, 6)))
    assert len(rows) == 2
    for a, b in zip(rows, batch, strict=True):  # the rows of allocate_batch
        np.testing.assert_array_equal(a.thrusts, b.thrusts)
        assert a.status is b.status and a.message == b.message
    with pytest.warns(DeprecationWarning, match="allocate_batch"):
        assert lp.allocate_many([]) == []

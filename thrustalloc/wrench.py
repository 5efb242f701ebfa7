"""A wrench given by a caller, checked: :func:`as_wrench`; and read-only arrays.

A wrench is ordered as the paper's ``C = [T; U]``: :data:`WRENCH_LABELS`, N·m and N.
:func:`wrench_and_size` is the check of the hot path (``allocate()``): a float64 array
or a list of floats passes in a few hundred nanoseconds, anything else is judged
element by element and refused with what was expected and what was found.
:func:`locked` makes the read-only arrays layouts and results hold.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import DemandError

__all__ = ["WRENCH_LABELS", "as_wrench", "locked", "one_line", "wrench_and_size"]

FloatArray = NDArray[np.float64]

#: Names of the wrench components, in the order every array uses.
WRENCH_LABELS = ("Tx", "Ty", "Tz", "Fx", "Fy", "Fz")

_F64 = np.dtype(np.float64)
_SIX = (6,)
_frombuffer = np.frombuffer


def locked(a: ArrayLike, dtype: object = _F64) -> NDArray[Any]:
    """A read-only copy of ``a`` that can never be made writeable again.

    The result is a view of an immutable ``bytes`` object, so
    ``setflags(write=True)`` raises ``ValueError``, for the view and for its base.

    Parameters
    ----------
    a : array_like
        Values (converted to ``dtype``).
    dtype : dtype, default float64
        Element type.

    Examples
    --------
    >>> a = locked([1.0, 2.0])
    >>> a.flags.writeable
    False
    """
    bytes_view = isinstance(a, np.ndarray) and a.base.__class__ is bytes
    if bytes_view and a.dtype == dtype and a.flags.c_contiguous:  # type: ignore[union-attr]
        return a  # type: ignore[return-value]  # a contiguous view of immutable bytes already
    arr = np.asarray(a, dtype=dtype)
    out = np.frombuffer(arr.tobytes(), dtype=arr.dtype)
    return out if arr.ndim == 1 else out.reshape(arr.shape)


def one_line(value: object, limit: int = 60) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters.

    Examples
    --------
    >>> one_line(list(range(30)), 20)
    '[0, 1, 2, 3, 4, ...'

    """
    text = " ".join(repr(value).split())  # one line
    return text if len(text) <= limit else text[: limit - 3] + "..."


_EXPECTED = f"expected shape (6,), six real finite numbers ordered {', '.join(WRENCH_LABELS)}"
_PLAIN = frozenset({float, int, np.float64})
_REAL = frozenset("fiu")


def _wrench_error(found: str) -> DemandError:
    return DemandError(f"wrench: {_EXPECTED}; found {found}")


def _element_kind(v: object) -> str:
    """Why one element of a wrench sequence is not a real number, or ``""``."""
    if isinstance(v, (bool, np.bool_)):
        return f"a boolean ({v!r})"
    if isinstance(v, np.ma.MaskedArray):
        return "a masked entry" if np.ma.getmaskarray(v).any() else ""
    if isinstance(v, (int, float, np.integer, np.floating)):
        return ""
    if isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in _REAL:
        return ""
    return f"{type(v).__name__} {one_line(v, 30)}"


def as_wrench(wrench: object) -> FloatArray:
    """Validate one wrench (see :meth:`thrustalloc.ThrusterConfig.check_wrench`).

    Examples
    --------
    >>> as_wrench([0, 0, 0.01, 0, 0, 0]).tolist()
    [0.0, 0.0, 0.01, 0.0, 0.0, 0.0]
    """
    return wrench_and_size(wrench)[0]


def wrench_and_size(wrench: object) -> tuple[FloatArray, float]:
    """Validate one wrench; return it with its largest magnitude ``max |C_j|``.

    Raises
    ------
    DemandError
        For anything but six real finite numbers.

    Examples
    --------
    >>> wrench_and_size([0, 0, 0.01, 0, 0, -0.02])[1]
    0.02
    """
    cls = wrench.__class__
    if cls is np.ndarray and wrench.dtype is _F64:  # type: ignore[attr-defined]
        if wrench.shape != _SIX:  # type: ignore[attr-defined]
            raise _wrench_error(f"shape {wrench.shape}")  # type: ignore[attr-defined]
        # a private contiguous copy that can never be made writeable (results keep it)
        w = _frombuffer(wrench.tobytes())  # type: ignore[attr-defined]
        t = w.tolist()
        total = sum(t)
        if total - total == 0.0:  # every entry finite (a NaN or inf makes it NaN)
            t.sort()  # one pass for both ends: cheaper than max() and min()
            hi, lo = t[5], t[0]
            return w, hi if hi >= -lo else -lo
    elif (cls is list or cls is tuple) and set(map(type, wrench)) <= _PLAIN:  # type: ignore[call-overload]
        try:
            w = np.frombuffer(np.array(wrench, dtype=float).tobytes())
        except OverflowError:
            raise _wrench_error(
                f"an integer beyond the float range in {one_line(wrench)}"
            ) from None
        if w.shape != (6,):
            raise _wrench_error(f"shape {w.shape}")
    else:
        w = locked(_general_wrench(wrench))
    size = np.abs(w).max()  # NaN or inf for any NaN/inf entry, and no overflow
    if not math.isfinite(size):
        raise _wrench_error(f"values that are not finite (must be finite) {w.tolist()}")
    return w, float(size)


def _general_wrench(wrench: object) -> FloatArray:
    """The slow path of :func:`as_wrench`: any other input, judged element by element."""
    if isinstance(wrench, (list, tuple)):
        for k, v in enumerate(wrench):
            why = _element_kind(v)
            if why:
                raise _wrench_error(f"{why} at position {k + 1}")
        try:
            a = np.asarray(wrench)
        except (ValueError, TypeError, OverflowError):
            raise _wrench_error(f"a ragged or mixed sequence {one_line(wrench)}") from None
    elif isinstance(wrench, np.ma.MaskedArray):
        if np.ma.getmaskarray(wrench).any():
            raise _wrench_error(f"a masked array with masked entries {one_line(wrench)}")
        a = np.asarray(wrench.data)
    elif isinstance(wrench, (str, bytes, bytearray, memoryview)) or not (
        hasattr(wrench, "__len__") or hasattr(wrench, "__array__")
    ):
        raise _wrench_error(f"{type(wrench).__name__} {one_line(wrench)}")
    else:
        try:
            a = np.asarray(wrench)
        except (ValueError, TypeError, OverflowError):
            raise _wrench_error(f"{type(wrench).__name__} {one_line(wrench)}") from None
    kind = a.dtype.kind
    if kind == "O" and a.shape == (6,):
        for k, v in enumerate(a):
            why = _element_kind(v)
            if why:
                raise _wrench_error(f"{why} at position {k + 1}")
        try:
            a = np.array(a.tolist(), dtype=float)
        except OverflowError:
            raise _wrench_error(
                f"an integer beyond the float range in {one_line(wrench)}"
            ) from None
        kind = "f"
    if kind not in _REAL:
        what = {
            "b": "booleans",
            "c": "complex numbers",
            "U": "strings",
            "S": "bytes",
            "O": "objects",
        }.get(kind, f"dtype {a.dtype}")
        raise _wrench_error(f"{what} {one_line(wrench)}")
    if a.shape != (6,):
        raise _wrench_error(f"shape {a.shape}")
    with np.errstate(over="ignore"):  # a long double beyond float64 becomes inf: refused
        return a.astype(np.float64)

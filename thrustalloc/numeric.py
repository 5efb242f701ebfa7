"""The one conversion of numbers: :func:`real_array` and its scalar form :func:`number`.

Every number from a layout, demand or scenario file, the command line or the API
(allocator options, ``set_limits``,
:class:`~thrustalloc.PulseModulator`)
goes through :func:`real_array`: text, booleans, complex numbers, integers beyond the
float range and non-finite values are refused with the project's own error
(:mod:`thrustalloc.errors`), naming where the value came from. Nothing is rounded to
infinity, no imaginary part is dropped, and no numpy warning escapes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from thrustalloc._input import short, type_name
from thrustalloc.errors import ConfigError

__all__ = ["MAX_FLOAT", "MAX_RATIO", "norm", "number", "real_array", "real_vector3"]

#: Largest float64, about 1.8e308: an integer beyond it is refused, not rounded to inf.
MAX_FLOAT = float(np.finfo(np.float64).max)
#: Largest dimensionless option (weights, ``eps``, ``residual_tol``), and the inverse of
#: the smallest weight: squared and multiplied by a layout's numbers it stays in float64.
MAX_RATIO = 1e12

#: What a value of each refused numpy dtype kind is called in a message.
_KIND_WORDS = {
    "b": "true/false",
    "c": "a complex number",
    "U": "text",
    "S": "bytes",
    "V": "a record",
    "M": "a date",
    "m": "a time span",
}
_PLAIN = frozenset({float, int, np.float64})


def _refuse(error: type[Exception], where: str, why: str) -> Exception:
    return error(f"{where}: {why}")


def _element(v: object, where: str, error: type[Exception]) -> float:
    """One element of :func:`real_array`'s input as a float (not yet checked finite)."""
    if isinstance(v, (bool, np.bool_)):
        raise _refuse(error, where, f"expected a number, found true/false {short(v)}")
    if isinstance(v, (complex, np.complexfloating)):
        raise _refuse(error, where, f"expected a real number, found complex {short(v)}")
    if isinstance(v, np.ndarray) and v.ndim == 0:
        return _element(v[()], where, error)
    if not isinstance(v, (int, float, np.integer, np.floating)):
        raise _refuse(error, where, f"expected a number, found {type_name(v)} {short(v)}")
    try:
        with np.errstate(over="ignore"):  # a long double beyond float64 becomes inf
            return float(v)
    except OverflowError:  # an int beyond the float range
        digits = int(int(v).bit_length() * math.log10(2)) + 1  # type: ignore[call-overload]
        raise _refuse(
            error,
            where,
            f"must be a finite number, found an integer of {digits} digits (beyond "
            f"{MAX_FLOAT:.3g})",
        ) from None


def real_array(
    value: object,
    where: str,
    error: type[Exception] = ConfigError,
    *,
    shape: tuple[int, ...] | None = None,
    allow_inf: bool = False,
    allow_nan: bool = False,
) -> NDArray[np.float64]:
    """``value`` as a new float64 array of real finite numbers, or one line of ``error``.

    The one conversion every number from a file, the command line or the API goes
    through (:func:`number` is its scalar form). Refused, each naming ``where`` and the
    value: text and bytes, booleans (``True`` is not 1 here), complex numbers (the
    imaginary part is never dropped), objects that are not numbers, masked entries,
    integers beyond the float range (``10**400``) and long doubles that round to
    infinity, NaN, and infinity (unless ``allow_inf``: then only NaN), and a shape other
    than ``shape`` when it is given.

    Parameters
    ----------
    value : array_like
        A number, a (nested) sequence of numbers or an array.
    where : str
        Start of the message (the file and item, the option or the argument).
    error : exception class, default ConfigError
        What is raised (``OptionError`` for options, ``DemandError`` for demands).
    shape : tuple of int, optional
        The shape required.
    allow_inf : bool, default False
        Accept ``inf`` and ``-inf`` (a rate limit of ``inf`` means none).
    allow_nan : bool, default False
        Accept NaN (for a caller whose own check of the values names them better).

    Raises
    ------
    ConfigError, or ``error``
        One line naming ``where``, what was expected and what was found.

    Examples
    --------
    >>> real_array([1, 2.5], "f_max").tolist()
    [1.0, 2.5]
    >>> real_array([1, 10**400], "f_max")
    Traceback (most recent call last):
    ...
    thrustalloc.errors.ConfigError: f_max[1]: must be a finite number, found an integer of 401 digits (beyond 1.8e+308)
    """  # noqa: E501
    if value.__class__ is np.ndarray and value.dtype == np.float64:  # type: ignore[attr-defined]
        arr = np.array(value)
    elif (value.__class__ is list or value.__class__ is tuple) and set(
        map(type, value)  # type: ignore[call-overload]
    ) <= _PLAIN:
        try:
            arr = np.array(value, dtype=np.float64)
        except OverflowError:
            arr = _judged(value, where, error)
    else:
        arr = _general(value, where, error)
    if shape is not None and arr.shape != shape:
        expected = "one number" if shape == () else f"shape {shape}"
        raise _refuse(error, where, f"expected {expected}, found shape {arr.shape}")
    if allow_inf and allow_nan:
        return arr
    if not allow_inf and not allow_nan and np.isfinite(arr).all():  # the common case, fast
        return arr
    bad = np.isinf(arr) if allow_nan else np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if bad.any():
        k = np.unravel_index(int(np.argmax(bad)), arr.shape) if arr.ndim else ()
        at = "".join(f"[{i}]" for i in k)
        found = short(value) if arr.ndim == 0 else repr(float(arr[k]))
        raise _refuse(error, where + at, f"must be a finite number, found {found}")
    return arr


def real_vector3(
    value: object, where: str, error: type[Exception] = ConfigError
) -> NDArray[np.float64]:
    """``value`` as a new read-only float64 array of 3 finite numbers, or one line of ``error``.

    The one rule for a position, velocity, rate, torque or force given in code
    (see :func:`real_array`).

    Examples
    --------
    >>> real_vector3([0, 1, 2], "position").tolist()
    [0.0, 1.0, 2.0]
    >>> real_vector3([0, 1], "position")
    Traceback (most recent call last):
    ...
    thrustalloc.errors.ConfigError: position: expected 3 finite numbers, found [0.0, 1.0]
    """
    arr = real_array(value, where, error, allow_inf=True, allow_nan=True)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise _refuse(error, where, f"expected 3 finite numbers, found {short(arr.tolist())}")
    arr.setflags(write=False)
    return arr


def _judged(value: object, where: str, error: type[Exception]) -> NDArray[np.float64]:
    """Element by element: the slow path of :func:`real_array`."""
    try:
        obj = np.array(value, dtype=object)
    except (ValueError, TypeError):
        raise _refuse(error, where, f"expected numbers, found {short(value)}") from None
    out = np.empty(obj.shape, dtype=np.float64)
    for k, v in np.ndenumerate(obj):
        if isinstance(v, np.ndarray) and v.ndim > 0:  # a ragged nest of arrays
            raise _refuse(error, where, f"expected numbers, found {short(value)}")
        out[k] = _element(v, where + "".join(f"[{i}]" for i in k), error)
    return out


def _general(value: object, where: str, error: type[Exception]) -> NDArray[np.float64]:
    if isinstance(value, (str, bytes, bytearray)):
        raise _refuse(error, where, f"expected a number, found {type_name(value)} {short(value)}")
    if isinstance(value, np.ma.MaskedArray):
        if np.ma.getmaskarray(value).any():
            raise _refuse(error, where, f"masked entries in {short(value)}")
        value = value.data
    if isinstance(value, (list, tuple)):
        return _judged(value, where, error)
    try:
        a = np.asarray(value)
    except (ValueError, TypeError, OverflowError):
        raise _refuse(error, where, f"expected numbers, found {short(value)}") from None
    kind = a.dtype.kind
    if kind == "O":
        return _judged(a, where, error)
    if kind in _KIND_WORDS:
        raise _refuse(
            error, where, f"expected real numbers, found {_KIND_WORDS[kind]} {short(value)}"
        )
    with np.errstate(over="ignore"):  # a long double beyond float64 becomes inf: refused
        return np.array(a, dtype=np.float64)


def number(
    v: object,
    where: str,
    error: type[Exception] = ConfigError,
    *,
    text: bool = False,
    allow_inf: bool = False,
    allow_nan: bool = False,
) -> float:
    """``v`` as a finite float: :func:`real_array` for one number.

    Bools, text (unless ``text``: then text that reads as a number, as the command line
    and CSV files give it), complex numbers, integers beyond the float range and
    non-finite values (unless ``allow_inf``, ``allow_nan``) are refused with ``error``
    naming ``where``.

    Raises
    ------
    ConfigError, or ``error``
        Naming ``where`` and what was found.

    Examples
    --------
    >>> number(3, "plant: mass")
    3.0
    >>> number("1e-3", "--sigma", text=True)
    0.001
    >>> number("1e400", "--sigma", text=True)
    Traceback (most recent call last):
    ...
    thrustalloc.errors.ConfigError: --sigma: must be a finite number, found '1e400'
    """
    if text and isinstance(v, str):
        try:
            x = float(v)
        except ValueError:
            raise _refuse(error, where, f"expected a number, found text {short(v)}") from None
        if _allowed(x, allow_inf, allow_nan):
            return x
        raise _refuse(error, where, f"must be a finite number, found {short(v)}")
    if isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim != 0):
        raise _refuse(error, where, f"expected one number, found {type_name(v)} {short(v)}")
    x = _element(v, where, error)
    if _allowed(x, allow_inf, allow_nan):
        return x
    raise _refuse(error, where, f"must be a finite number, found {short(v)}")


def _allowed(x: float, allow_inf: bool, allow_nan: bool) -> bool:
    return math.isfinite(x) or (allow_nan if math.isnan(x) else allow_inf)


def norm(x: NDArray[np.float64]) -> float:
    """The Euclidean norm of finite ``x`` without overflow (``|x|`` up to 1.8e308 each).

    ``np.linalg.norm`` squares the entries, so a residual of 1e200 comes out as inf
    with a RuntimeWarning; here the entries are scaled by the largest first when the
    plain sum of squares would overflow (otherwise the result is ``np.linalg.norm``'s,
    bit for bit).

    Examples
    --------
    >>> norm(np.array([3.0, 4.0])), norm(np.array([3e300, 4e300]))
    (5.0, 5e+300)
    """
    with np.errstate(over="ignore"):
        plain = float(np.linalg.norm(x))
    if plain < math.inf:
        return plain
    big = float(np.max(np.abs(x)))
    if not big < math.inf:
        return big  # inf or NaN entries: as they are
    with np.errstate(over="ignore"):
        return big * float(np.linalg.norm(x / big))

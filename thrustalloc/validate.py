"""The checks of parsed input shared by layout files, scenario files and options.

One function per rule: a table with only known keys (:func:`unknown_keys`, with the
closest valid key as a hint), a finite number (:func:`number`, :func:`positive`,
:func:`non_negative`; the conversion itself is :mod:`thrustalloc.numeric`'s), a 3-vector
(:func:`vector3`), a table (:func:`table`), an integer, a true/false and one of some
words in a file (:func:`integer`, :func:`boolean`, :func:`choice`), and a count given in
Python or on the command line (``parse_int``, :func:`parse_positive_int`). Layout
and demand files (:mod:`thrustalloc.files`), scenario files (:mod:`thrustalloc.sim`) and
the studies call these; each raises the error its caller names (``ConfigError`` by
default for files, ``OptionError`` for counts) with a message that starts with ``where``.
"""

from __future__ import annotations

import difflib
import operator
from collections.abc import Mapping, Sequence
from typing import Any

from thrustalloc._input import short, type_name
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.numeric import MAX_FLOAT, number, real_array

__all__ = [
    "MAX_FLOAT",
    "MAX_INT_DIGITS",
    "boolean",
    "choice",
    "closest",
    "integer",
    "non_negative",
    "number",
    "parse_int",
    "parse_positive_int",
    "positive",
    "real_array",
    "table",
    "unknown_keys",
    "vector3",
]


def closest(key: str, valid: Sequence[str]) -> str:
    """The entry of ``valid`` closest to ``key`` (for a "did you mean" hint).

    Examples
    --------
    >>> closest("duratoin", ["name", "duration", "layout"])
    'duration'
    """
    match = difflib.get_close_matches(key, valid, n=1, cutoff=0.0)
    return match[0] if match else valid[0]


def unknown_keys(obj: Mapping[str, Any], valid: Sequence[str], where: str) -> None:
    """Raise for the first key of ``obj`` that is not in ``valid``.

    Raises
    ------
    ConfigError
        Naming ``where``, the key, the closest valid key and all valid keys.

    Examples
    --------
    >>> unknown_keys({"mas": 3}, ("mass", "inertia"), "plant")
    Traceback (most recent call last):
    ...
    thrustalloc.errors.ConfigError: plant: unknown key 'mas'; did you mean 'mass'? (valid keys: mass, inertia)
    """  # noqa: E501
    for key in obj:
        if key not in valid:
            raise ConfigError(
                f"{where}: unknown key {short(key)}; did you mean "
                f"{closest(str(key)[:100], valid)!r}? (valid keys: {', '.join(valid)})"
            )


def positive(v: object, where: str) -> float:
    """``v`` as a finite float > 0 (see :func:`number`).

    Examples
    --------
    >>> positive(0.1, "control_period")
    0.1
    """
    x = number(v, where)
    if x <= 0:
        raise ConfigError(f"{where}: must be > 0, found {x:g}")
    return x


def vector3(v: object, where: str) -> list[float]:
    """``v`` as a list of 3 finite floats.

    Examples
    --------
    >>> vector3([0, 1, 2], "com")
    [0.0, 1.0, 2.0]
    """
    if not isinstance(v, (list, tuple)):
        raise ConfigError(
            f"{where}: expected a list of 3 numbers [x, y, z], found {type_name(v)} {short(v)}"
        )
    if len(v) != 3:
        raise ConfigError(f"{where}: expected 3 numbers [x, y, z], found {len(v)}")
    return [number(x, f"{where}[{k}]") for k, x in enumerate(v)]


def table(v: object, where: str, keys: Sequence[str]) -> Mapping[str, Any]:
    """``v`` if it is a table whose keys are all in ``keys`` (see :func:`unknown_keys`).

    Examples
    --------
    >>> table({"mass": 3.0}, "plant", ("mass", "inertia"))
    {'mass': 3.0}
    """
    if not isinstance(v, Mapping):
        raise ConfigError(f"{where}: expected a table, found {type_name(v)} {v!r}")
    unknown_keys(v, keys, where)
    return v


#: Most digits of a count given as text (Python refuses more than 4,300 by default).
MAX_INT_DIGITS = 100


def parse_int(value: Any, what: str, minimum: int = 1) -> int:
    """``value`` as an integer >= ``minimum``, or :class:`OptionError` naming ``what``.

    Accepts ints, numpy integers and strings of digits (as given on the command line,
    ``_`` allowed between digits); refuses bools, floats and smaller numbers.

    Examples
    --------
    >>> parse_int("20_000", "--runs"), parse_int(0, "seed", minimum=0)
    (20000, 0)
    """
    expected = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
    bad = OptionError(f"{what} {value!r}: expected {expected}")
    if isinstance(value, bool):
        raise bad
    if isinstance(value, str):
        text = value.strip().replace("_", "")
        if not text.isdigit() or not text.isascii():
            raise bad
        if len(text.lstrip("0")) > MAX_INT_DIGITS:
            raise OptionError(f"{what} {short(value)}: more than {MAX_INT_DIGITS} digits")
        value = int(text)
    try:
        value = operator.index(value)  # ints and numpy integers, not floats
    except TypeError:
        raise bad from None
    if value < minimum:
        raise bad
    return value


def parse_positive_int(value: Any, what: str) -> int:
    """``value`` as an integer >= 1 (``parse_int`` with ``minimum=1``).

    Examples
    --------
    >>> parse_positive_int("4", "--chunk-size")
    4
    """
    return parse_int(value, what, 1)


def non_negative(v: object, where: str) -> float:
    """``v`` as a finite float >= 0 (see :func:`number`).

    Examples
    --------
    >>> non_negative(0, "errors: sigma")
    0.0
    """
    x = number(v, where)
    if x < 0:
        raise ConfigError(f"{where}: must be >= 0, found {x:g}")
    return x


def integer(v: object, where: str, minimum: int = 0) -> int:
    """``v`` as an int >= ``minimum``, as a file gives it: no bool, float or text.

    Examples
    --------
    >>> integer(7, "errors: seed")
    7
    """
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(
            f"{where}: expected an integer >= {minimum}, found {type_name(v)} {short(v)}"
        )
    if v < minimum:
        raise ConfigError(f"{where}: must be an integer >= {minimum}, found {short(v)}")
    return v


def boolean(v: object, where: str) -> bool:
    """``v`` if it is true or false (a TOML boolean, not a number or text).

    Examples
    --------
    >>> boolean(True, "controller: feedforward")
    True
    """
    if not isinstance(v, bool):
        raise ConfigError(f"{where}: expected true or false, found {type_name(v)} {short(v)}")
    return v


def choice(v: object, where: str, valid: Sequence[str]) -> str:
    """``v`` if it is one of the words ``valid``.

    Examples
    --------
    >>> choice("cw", "orbit: model", ("cw", "nonlinear"))
    'cw'
    """
    if not isinstance(v, str) or v not in valid:
        raise ConfigError(
            f"{where}: unknown {short(v)}; use one of {', '.join(repr(x) for x in valid)}"
        )
    return v

"""The C side's memory as ctypes sees it: a mirror of ``prefix_state``.

The loader checks the mirror's size against ``prefix_state_size()`` before it uses it,
so a header and a mirror that drift apart fail at load, not in a call.
"""

from __future__ import annotations

import ctypes
from typing import Any

__all__ = ["bind", "state_type"]

_D = ctypes.c_double
_I = ctypes.c_int
_P = ctypes.c_void_p

#: The exported functions and their argument types (``prefix_`` + name).
FUNCTIONS = (
    ("init", [_P]),
    ("allocate", [_P, _P, _P]),
    ("allocate_many", [_P, _I, _P, _P, _P, _P]),
    ("set_limits", [_P, _P, _P]),
    ("reset_limits", [_P]),
    ("set_previous", [_P, _P]),
    ("state_size", []),
)


def state_type(n: int) -> type[ctypes.Structure]:
    """A ctypes mirror of ``prefix_state`` for ``n`` thrusters.

    Parameters
    ----------
    n : int
        Thrusters.

    Returns
    -------
    type
        A :class:`ctypes.Structure` with the fields of the header, in its order.

    Examples
    --------
    >>> ctypes.sizeof(state_type(16)) > 0
    True
    """
    cols = n + 13

    class Lp(ctypes.Structure):
        _fields_ = [
            ("x", _D * cols),
            ("d", _D * (cols + 1)),
            ("lb", _D * cols),
            ("ub", _D * cols),
            ("binv", _D * 49),
            ("b", _D * 7),
            ("objective", _D),
            ("basis", _I * 7),
            ("state", _I * cols),
            ("valid", _I),
            ("duals", _I),
            ("since", _I),
            ("picked", _I),
            ("entry", _I),
        ]

    fields: list[tuple[str, Any]] = [("lp", Lp * 3)]
    fields += [(name, _D * n) for name in ("f_min_set", "f_max_set", "f_min", "f_max")]
    fields += [(name, _D * n) for name in ("lo", "hi", "prev")]
    fields += [("has_prev", _I), ("bounds_set", _I), ("iterations", _I), ("budget", _I)]
    fields += [("use_table", _I)]
    fields += [("error", _D)]
    fields += [("alpha", _D * (cols + 1))]
    fields += [(name, _D * cols) for name in ("t_lo", "t_hi", "a_abs")]
    fields += [(name, _D * 7) for name in ("rho", "col", "w", "r", "y")]
    fields += [("fact", _D * 98), ("cand", _I * cols), ("flips", _I * cols)]
    return type("State", (ctypes.Structure,), {"_fields_": fields})


def bind(lib: ctypes.CDLL, prefix: str, n: int) -> tuple[dict[str, Any], ctypes.Structure]:
    """The library's functions, typed, and a zeroed state of the checked mirror type.

    Parameters
    ----------
    lib : ctypes.CDLL
        The loaded library of a generated pair.
    prefix : str
        Its prefix.
    n : int
        Thrusters.

    Returns
    -------
    functions : dict
        Name (without the prefix) to ctypes function.
    state : ctypes.Structure
        A state to pass to them (not yet initialised).

    Raises
    ------
    RuntimeError
        The mirror's size is not ``prefix_state_size()``.
    """
    fn = {}
    for name, args in FUNCTIONS:
        f = getattr(lib, f"{prefix}_{name}")
        f.argtypes = args
        f.restype = ctypes.c_ulong if name == "state_size" else _I
        fn[name] = f
    State = state_type(n)
    size = int(fn["state_size"]())
    if ctypes.sizeof(State) != size:
        raise RuntimeError(f"{prefix}_state is {size} bytes, its mirror {ctypes.sizeof(State)}")
    return fn, State()

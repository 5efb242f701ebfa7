"""The data of a layout's lp allocator and the C source made from it.

:func:`flight_data` computes, from a layout and the ``lp`` allocator's options, every
number the C code needs, exactly as :class:`~thrustalloc.allocators.lp.LpAllocator`
computes it (scaled thrusts ``u = F / f_max``, wrench rows ``W_v C / f_ref``, the
tie-broken fuel weights, the crash bases of the three LPs, the verdict's tolerances);
:func:`~thrustalloc.flight.render.render` fills the templates in ``templates/`` with
them. Every double is written with ``%.17g``, so the C constants are the Python values
bit for bit.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL
from thrustalloc.allocators._solved import FAR_FACTOR
from thrustalloc.allocators.base import HUGE_FACTOR
from thrustalloc.allocators.certificate import SATURATED_RTOL
from thrustalloc.allocators.limits import rate_limit
from thrustalloc.allocators.lp import (
    ERROR_ATOL,
    ERROR_RTOL,
    TIE_BREAK,
    TIGHT_RESIDUAL,
    LpAllocator,
)
from thrustalloc.allocators.verdict import CERT_RTOL, WRENCH_RTOL, wrench_scale
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import resolve_length
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.flight.starts import start_tables
from thrustalloc.solvers.dualsimplex_ import independent_columns

__all__ = ["ITERATION_BOUND", "FlightData", "flight_data", "valid_prefix"]

FloatArray = NDArray[np.float64]

#: Seed of the fixed pseudo-random tie-break of the fuel weights (as ``lp`` draws it).
TIE_SEED = 20110101

#: The iteration bound of one call is ``a * (n + 13) + b`` pivots (``n`` thrusters).
ITERATION_BOUND = (20, 200)

_PREFIX = re.compile(r"[a-z_][a-z0-9_]{0,39}")


@dataclass(frozen=True, eq=False)
class FlightData:
    """Everything the generated C code holds as ``static const`` data.

    Attributes
    ----------
    config : ThrusterConfig
        The layout.
    options : dict
        The ``lp`` options it was made with (``weights``, ``length``, ``max_rate``,
        ``dt``), as the library's allocator stores them.
    arrays : dict of str to ndarray
        Named float arrays (``D``, the three LPs' matrices ``R0``..``R2`` row by row with
        each row padded with zeros to an even width, ``C0``..``C2``, ``RS``, ``CS``,
        ``WV``, ``F_MIN``, ``F_MAX``, ``RATED``, ``SLACK``, ``SB0`` and ``SB1`` (the
        start tables' ``B^-1``) and, with a rate limit, ``STEP``).
    cold : tuple of ndarray
        The crash bases of the three LPs.
    tables : dict of str to ndarray
        The int arrays of the start-basis tables of the LPs that have one
        (:func:`~thrustalloc.flight.starts.start_tables`), named with the LP's number;
        their ``B^-1`` are ``SB0``, ``SB1`` in ``arrays``.
    scalars : dict of str to float
        ``HUGE``, ``WRENCH_TOL``, ``TIGHT_TOL``, ``F_REF``, ``LENGTH`` and the
        library's ``ERROR_RTOL``, ``ERROR_ATOL``, ``CERT_RTOL``, ``LIMIT_RTOL``,
        ``SAT_RTOL`` (the certificate's ``SATURATED_RTOL``) and ``FAR_FACTOR``.
    """

    config: ThrusterConfig
    options: dict[str, Any]
    arrays: dict[str, FloatArray]
    cold: tuple[NDArray[np.int64], ...]
    tables: dict[str, NDArray[np.int64]]
    scalars: dict[str, float]

    @property
    def rate_limited(self) -> bool:
        """True when the allocator has a rate limit (``max_rate`` and ``dt``)."""
        return "STEP" in self.arrays


def valid_prefix(prefix: object) -> str:
    """``prefix`` if it can name the C files and functions, else :class:`OptionError`.

    Parameters
    ----------
    prefix : object
        Lower-case C identifier of at most 40 characters (``[a-z_][a-z0-9_]*``).

    Returns
    -------
    str
        The prefix.

    Raises
    ------
    OptionError
        For anything else, naming the fix.

    Examples
    --------
    >>> valid_prefix("adcs_thrusters")
    'adcs_thrusters'
    """
    if isinstance(prefix, str) and _PREFIX.fullmatch(prefix):
        return prefix
    raise OptionError(
        f"prefix {prefix!r}: give a lower-case C identifier of at most 40 characters "
        "(letters a-z, digits, '_', not starting with a digit), e.g. thrustalloc_lp"
    )


def _crash_basis(A: FloatArray, prefer: NDArray[np.int64]) -> NDArray[np.int64]:
    """``m`` linearly independent columns of ``A``, taken greedily in ``prefer`` order.

    The simplex backend's crash basis
    (:func:`~thrustalloc.solvers.dualsimplex_.independent_columns`), or a
    :class:`ConfigError` for a layout whose ``D`` has rank below 6.
    """
    chosen = independent_columns(A, prefer)
    if len(chosen) == A.shape[0]:
        return chosen
    raise ConfigError(
        f"the layout's D has rank {len(chosen)} < 6: the flight allocator needs thrusters "
        "that make every wrench direction (check the layout with `thrustalloc check`)"
    )


def _row_major(A: FloatArray) -> FloatArray:
    """``A`` row by row, each row padded with zeros to an even width (vector lanes)."""
    m, n = A.shape
    out = np.zeros((m, n + n % 2))
    out[:, :n] = A
    return out.ravel()


def _crash_order(n: int, total: int, slacks: int) -> NDArray[np.int64]:
    """Slack columns first, then those with an infinite bound, then the thrusts."""
    first = np.arange(total - slacks, total)
    infinite = np.arange(n, total - slacks)
    return np.concatenate([first, infinite, np.arange(n)]).astype(np.int64)


def flight_data(
    config: ThrusterConfig,
    *,
    weights: ArrayLike | None = None,
    length: float | None = None,
    max_rate: ArrayLike | None = None,
    dt: float | None = None,
) -> FlightData:
    """The data of the ``lp`` allocator of ``config`` with these options.

    The options are checked by building the library's own
    :class:`~thrustalloc.allocators.lp.LpAllocator` with them (its messages, its rules).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    weights, length, max_rate, dt
        The ``lp`` options of the same names.

    Returns
    -------
    FlightData

    Raises
    ------
    OptionError
        An option the ``lp`` allocator refuses.
    ConfigError
        A layout whose ``D`` has rank below 6.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> data = flight_data(ta.load_config("paper16"))
    >>> data.arrays["R2"].shape, data.rate_limited
    ((210,), False)
    """
    if not isinstance(config, ThrusterConfig):
        raise OptionError(f"config must be a ThrusterConfig, found {type(config).__name__}")
    alloc = LpAllocator(config, weights=weights, length=length, max_rate=max_rate, dt=dt)
    n = config.n
    w = np.ones(n) if alloc.weights is None else np.array(alloc.weights, dtype=float)
    L = resolve_length(config, length)
    wv = np.array([1 / L] * 3 + [1.0] * 3)
    f_scale = np.array(config.f_max)
    f_ref = float(config.f_max.max())
    rs = wv / f_ref
    M = rs[:, None] * config.D * f_scale
    g = np.random.default_rng(TIE_SEED).uniform(0.25, 1.0, n)
    cost = w * f_scale / f_ref * (1 + TIE_BREAK * g)
    A1 = np.hstack([M, -np.eye(6), np.eye(6)])
    c1 = np.concatenate([np.zeros(n), np.ones(12)])
    A2 = np.zeros((7, n + 13))
    A2[:6, : n + 12] = A1
    A2[6, : n + 12] = c1
    A2[6, n + 12] = 1.0
    c2 = np.concatenate([cost, np.zeros(13)])
    cold = (
        _crash_basis(M, np.arange(n, dtype=np.int64)),
        _crash_basis(A1, _crash_order(n, n + 12, 0)),
        _crash_basis(A2, _crash_order(n, n + 13, 1)),
    )
    tol = WRENCH_RTOL * wrench_scale(config)
    arrays = {
        "D": np.array(config.D).ravel(),
        "R0": _row_major(M),
        "R1": _row_major(A1),
        "R2": _row_major(A2),
        "C0": cost,
        "C1": c1,
        "C2": c2,
        "RS": rs,
        "CS": f_scale,
        "WV": wv,
        "F_MIN": np.array(config.f_min),
        "F_MAX": np.array(config.f_max),
        "RATED": config.f_max * (1 + LIMIT_RTOL),
        "SLACK": LIMIT_RTOL * config.f_max,
    }
    lb = np.array(config.f_min) / f_scale
    lbs = [np.concatenate([lb, np.zeros(k)]) for k in (0, 12, 13)]
    ubs = [np.concatenate([np.ones(n), np.full(k, np.inf)]) for k in (0, 12, 13)]
    tables = {}
    starts = start_tables([M, A1, A2], [cost, c1, c2], lbs, ubs, ERROR_RTOL, ERROR_ATOL)
    for k, t in enumerate(starts):
        if not len(t["START_LIST"]):
            continue  # no table for this LP
        arrays[f"SB{k}"] = t.pop("SB")
        tables.update({f"{name}{k}": v for name, v in t.items()})
    rate = rate_limit(config, max_rate, dt, "lp")[0]
    if rate is not None:
        arrays["STEP"] = np.array(rate.step, dtype=float)
    scalars = {
        "HUGE": HUGE_FACTOR * float((np.abs(config.D) @ config.f_max).max()),
        "WRENCH_TOL": tol,
        "TIGHT_TOL": tol * TIGHT_RESIDUAL,
        "F_REF": f_ref,
        "LENGTH": L,
        "ERROR_RTOL": ERROR_RTOL,
        "ERROR_ATOL": ERROR_ATOL,
        "CERT_RTOL": CERT_RTOL,
        "LIMIT_RTOL": LIMIT_RTOL,
        "SAT_RTOL": SATURATED_RTOL,
        "FAR_FACTOR": FAR_FACTOR,
    }
    options = {k: alloc.options[k] for k in ("weights", "length", "max_rate", "dt")}
    return FlightData(config, options, arrays, cold, tables, scalars)


# ---------------------------------------------------------------------- C text

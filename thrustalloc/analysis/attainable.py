r"""The attainable wrench set along given directions: support function and axis extremes.

The attainable set is the zonotope :math:`Z = \\{D F : f_{min} \\le F \\le f_{max}\\}`;
:func:`support_function` is its extent along any direction and :func:`axis_extremes`
the largest torque and force along each signed body axis, with the other components
free or held at zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.errors import OptionError

__all__ = ["AXES", "UNITS", "AxisExtremes", "axis_extremes", "support_function"]

FloatArray = NDArray[np.float64]

#: The 12 signed body axes of the wrench space, in the order reports list them.
AXES = tuple(f"{s}{label}" for label in WRENCH_LABELS for s in "+-")

#: Unit of each wrench component, in the order of ``WRENCH_LABELS``.
UNITS = ("N·m",) * 3 + ("N",) * 3


def support_function(config: ThrusterConfig, directions: ArrayLike) -> FloatArray:
    r"""Support function of the attainable wrench set along each direction.

    .. math::

        h_Z(u) = \max_{f_{min} \le F \le f_{max}} u^T D F
               = \sum_i \max(u^T h_i f_{min,i},\ u^T h_i f_{max,i})

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    directions : array_like, shape (6,) or (k, 6)
        Directions ``u`` in wrench space (not normalised here).

    Returns
    -------
    ndarray, shape () or (k,)
        ``h_Z(u)``, in the units of ``u^T C`` (N·m and N per unit of ``u``).
    """
    u = np.asarray(directions, dtype=float)
    if u.shape[-1:] != (6,) or u.ndim > 2:
        raise OptionError(f"directions: expected shape (6,) or (k, 6), found {u.shape}")
    proj = u @ config.D  # (..., n)
    return np.maximum(proj * config.f_min, proj * config.f_max).sum(axis=-1)


@dataclass(frozen=True)
class AxisExtremes:
    r"""The largest wrench component along one signed body axis.

    Attributes
    ----------
    axis : str
        ``"+Tx"`` ... ``"-Fz"``.
    unit : str
        ``"N·m"`` or ``"N"``.
    support : float
        Largest value of that component over all attainable wrenches, the other five
        components free (the support function :math:`h_Z(\\pm e_k)`).
    pure : float or None
        Largest value of that component with the other five components exactly zero
        (a linear programme). ``None`` when no attainable wrench has the other five
        components zero (possible only with ``f_min > 0``).
    """

    axis: str
    unit: str
    support: float
    pure: float | None


def axis_extremes(config: ThrusterConfig) -> list[AxisExtremes]:
    """Support-function and pure-wrench extremes along the 12 signed body axes.

    The pure extremes solve, for each axis ``k`` and sign ``s``,
    ``max t  s.t.  D F = s t e_k,  f_min <= F <= f_max`` with the HiGHS backend of
    :mod:`thrustalloc.solvers` (one prepared LP, 12 solves).

    Returns
    -------
    list of AxisExtremes
        In the order of :data:`AXES`.
    """
    from thrustalloc.solvers import LP, SolverStatus, get_backend

    n = config.n
    eye = np.eye(6)
    support = support_function(config, np.concatenate([eye, -eye]))
    # variables [F (n), w (6)] with D F - w = 0; free w_k, the other w_j fixed at 0
    a_eq = np.hstack([config.D, -eye])
    lb = np.concatenate([config.f_min, np.zeros(6)])
    ub = np.concatenate([config.f_max, np.zeros(6)])
    prepared = get_backend("highs").prepare(
        LP(np.zeros(n + 6), A_eq=a_eq, b_eq=np.zeros(6), lb=lb, ub=ub)
    )
    out = []
    for k in range(6):
        for sign in (1.0, -1.0):
            c = np.zeros(n + 6)
            c[n + k] = -sign  # maximise sign * w_k
            lo, hi = lb.copy(), ub.copy()
            lo[n + k], hi[n + k] = -np.inf, np.inf
            sol = prepared.solve(c=c, lb=lo, ub=hi)
            pure = -sol.objective if sol.status is SolverStatus.OPTIMAL else None
            j = k if sign > 0 else 6 + k
            out.append(
                AxisExtremes(
                    axis=f"{'+' if sign > 0 else '-'}{WRENCH_LABELS[k]}",
                    unit=UNITS[k],
                    support=float(support[j]) + 0.0,  # + 0.0: never a negative zero
                    pure=None if pure is None else float(pure) + 0.0,
                )
            )
    return out

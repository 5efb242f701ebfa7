"""Lower bounds of the compiled branch and bound (numba): its rows and its penalties.

:func:`cut_rhs` gives the right-hand side of a node's minimum-value row (the
strengthening of ``thrustalloc.solvers.branch``); :func:`penalties` the least rise
of a node's LP value when one basic variable is pushed to 0 or to its threshold, from
one dual simplex step of the kernel (:mod:`thrustalloc.solvers._simplex_kernel`).
Imported by :mod:`thrustalloc.solvers._branch_kernel` only; imports numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._simplex_kernel import HF, HI

__all__ = ["FREE", "OFF", "ON", "cut_rhs", "penalties"]

#: What a node says of a variable: free in its bounds, off (0), on (at least ``s``).
FREE, OFF, ON = 0, 1, 2


@njit(cache=True, nogil=True)
def cut_rhs(a, beta, lb, ub, least, code, tiny):  # pragma: no cover - compiled
    """Least ``P = sum_{a_i > 0} a_i x_i`` of any point of the node with ``a x = beta``.

    ``s_i = max(least_i, lb_i)`` is the least nonzero value of a variable that may be
    nonzero (not off, ``s_i <= ub_i``); ``m+`` (``m-``) the least ``|a_i| s_i`` over
    those with ``a_i > 0`` (``< 0``), ``N = P - beta``. With ``beta > 0``: ``P > 0``,
    so ``P >= m+``; if ``m+ > beta`` then ``N > 0``, so ``N >= m-`` too. With
    ``beta < 0`` the same with the sides swapped. ``inf`` when no point exists.
    """
    mp = np.inf
    mn = np.inf
    for i in range(a.shape[0]):
        ai = a[i]
        if ai == 0.0 or code[i] == OFF:
            continue
        s = max(least[i], lb[i])
        if s > ub[i] or s <= 0.0:
            s = 0.0 if s <= 0.0 else np.inf
        if ai > 0.0:
            mp = min(mp, ai * s)
        else:
            mn = min(mn, -ai * s)
    if beta > tiny:
        if mp <= beta:
            return beta
        return max(mp, mn + beta)
    if beta < -tiny:
        if mn <= -beta:
            return 0.0
        return max(mp, mn + beta)
    return 0.0


@njit(cache=True, nogil=True)
def penalties(F, iw, r, v, up_to):  # pragma: no cover - compiled
    """Least rises of the LP value when the basic variable of row ``r`` moves.

    Down from ``v`` to 0, or up to ``up_to``: the value change times the first dual
    ratio (one dual simplex step from the node's basis; a lower bound on the LP of a
    child, whose feasible set lies within that of the node with this bound changed).

    Returns ``(down, up)``; 0 where no entering variable was found (no claim).
    """
    m = iw[0]
    N = iw[1]
    o_binv = HF + 4 * N + m
    o_d = o_binv + m * m
    o_a = o_d + N
    t_down = np.inf  # x_p above its new upper bound 0: sigma = -1
    t_up = np.inf  # x_p below its new lower bound: sigma = +1
    for j in range(N):
        s = iw[HI + m + j]
        if s == 0 or F[HF + N + j] == F[HF + 2 * N + j]:  # basic, or fixed
            continue
        a = 0.0
        for k in range(m):
            a += F[o_binv + r * m + k] * F[o_a + k * N + j]
        if abs(a) <= 1e-11:
            continue
        dj = F[o_d + j]
        low = s == 1 or s == 3
        dd = dj if low else -dj
        if dd < 0.0:
            dd = 0.0
        t = dd / abs(a)
        # eligible for sigma = +1: at a lower bound with a < 0, at an upper with a > 0
        if (low and a < 0.0) or (not low and a > 0.0):
            t_up = min(t_up, t)
        else:
            t_down = min(t_down, t)
    down = v * t_down if t_down < np.inf else 0.0
    up = (up_to - v) * t_up if t_up < np.inf else 0.0
    return down, up

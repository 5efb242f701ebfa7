"""The batch paths' compiled row loops (numba): the verdict's row tests and the null shift.

:func:`met_rows` is :meth:`~thrustalloc.allocators.verdict.Verdict.met_rows` (the met
rule of :meth:`~thrustalloc.allocators.verdict.Verdict.met`, row by row) in one pass
over the rows, with the constants the verdict packs
(:meth:`~thrustalloc.allocators.verdict.Verdict.packed`); :func:`null_shift` is the
``nullspace`` allocator's shift along its null vector for many rows. Imported by the
batch paths when they first run, never by ``import thrustalloc``.
"""

from __future__ import annotations

import numpy as np

from thrustalloc.solvers.jitcache import njit

__all__ = ["met_rows", "null_shift"]


@njit(cache=True, nogil=True)
def met_rows(T, W, C, met, inside, R, E):  # pragma: no cover - compiled
    """Row ``r``: ``inside[r]``, ``met[r]``, ``R[r] = D T[r] - W[r]`` and ``E[r] = max |R[r]|``.

    ``T`` (k, n) thrusts, ``W`` (k, m) demands, ``C`` = ``s`` (n, unused) | ``lo`` (n)
    | ``hi`` (n) | ``D`` (m x n, row-major) | ``wv`` (m) | ``tol`` | ``l2`` (1:
    ``|wv (D x - w)|^2 <= tol^2``, 0: ``max |D x - w| <= tol``). Inside: ``lo <= x <=
    hi`` (False for NaN); met: inside and the wrench test, as in :meth:`Verdict.met`.
    ``E`` of length 0: not computed.
    """
    k, n = T.shape
    m = W.shape[1]
    o = 3 * n
    o_w = o + m * n
    tol = C[o_w + m]
    tol2 = tol * tol
    l2 = C[o_w + m + 1] != 0.0
    errors = E.shape[0] == k  # the largest residuals wanted
    for r in range(k):
        ins = True
        for j in range(n):
            x = T[r, j]
            if not (C[n + j] <= x and x <= C[2 * n + j]):
                ins = False
        ok = True
        total = 0.0
        big = 0.0  # max |R[r]|, NaN when an entry is
        for i in range(m):
            s = 0.0
            for j in range(n):
                s += C[o + i * n + j] * T[r, j]
            s -= W[r, i]
            R[r, i] = s
            if s != s:
                big = np.nan
            elif abs(s) > big:  # False once big is NaN
                big = abs(s)
            if l2:
                s *= C[o_w + i]
                total += s * s
            elif not abs(s) <= tol:
                ok = False
        if l2:
            ok = total <= tol2
        inside[r] = ins
        met[r] = ins and ok
        if errors:
            E[r] = big


@njit(cache=True, nogil=True)
def null_shift(T, lo, v):  # pragma: no cover - compiled
    """Each row ``x`` of ``T`` moved to ``x + a v``, ``a = max_j (lo_j - x_j) / v_j``, in place.

    A NaN ratio makes ``a`` NaN, as ``np.max`` does.
    """
    k, n = T.shape
    for r in range(k):
        a = -np.inf
        for j in range(n):
            t = (lo[j] - T[r, j]) / v[j]
            if t > a or t != t:
                a = t
                if t != t:
                    break
        for j in range(n):
            T[r, j] = T[r, j] + a * v[j]

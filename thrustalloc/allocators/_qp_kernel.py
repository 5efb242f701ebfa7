"""The ``qp`` hot path's compiled pieces (numba): the linear cost and the met test.

:func:`linear_cost` is ``q = G C + q0``; :func:`scaled_met` is
:meth:`~thrustalloc.allocators.verdict.Verdict.met` (the rule) on thrusts given in the
solver's scaled units, with the constants the verdict packs
(:meth:`~thrustalloc.allocators.verdict.Verdict.packed`). Imported when an allocator
that uses them is built, never by ``import thrustalloc``.
"""

from __future__ import annotations

from thrustalloc.solvers.jitcache import njit

__all__ = ["linear_cost", "scaled_met"]


@njit(cache=True, nogil=True)
def linear_cost(G, q0, w, q):  # pragma: no cover - compiled
    """``q = G w + q0`` (``G``: (n, m)), into ``q``."""
    n, m = G.shape
    for j in range(n):
        v = q0[j]
        for i in range(m):
            v += G[j, i] * w[i]
        q[j] = v


@njit(cache=True, nogil=True)
def scaled_met(u, w, C, out):  # pragma: no cover - compiled
    """``out = s * u``; True when ``Verdict.met(out, w)`` would be.

    ``C`` = ``s`` (n) | ``lo`` (n) | ``hi`` (n) | ``D`` (m x n, row-major) | ``wv`` (m)
    | ``tol`` | ``l2`` (1: ``|wv (D out - w)|^2 <= tol^2``, 0: ``max |D out - w| <=
    tol``). A NaN fails the bound test, as in :meth:`Verdict.met`.
    """
    n = u.shape[0]
    m = w.shape[0]
    inside = True
    for j in range(n):
        x = C[j] * u[j]
        out[j] = x
        if not (C[n + j] <= x and x <= C[2 * n + j]):
            inside = False
    if not inside:
        return False
    o = 3 * n
    o_w = o + m * n
    tol = C[o_w + m]
    l2 = C[o_w + m + 1] != 0.0
    total = 0.0
    for i in range(m):
        r = -w[i]
        for j in range(n):
            r += C[o + i * n + j] * out[j]
        if l2:
            r *= C[o_w + i]
            total += r * r
        elif abs(r) > tol:
            return False
    return total <= tol * tol if l2 else True

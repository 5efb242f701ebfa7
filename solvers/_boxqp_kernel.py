r"""Compiled primal active-set solver for small dense box-constrained QPs (numba).

This module imports numba at import time; it is imported only when a problem is
prepared on the ``boxqp`` backend (:mod:`thrustalloc.solvers.boxqp`).

Problem solved here::

    min 0.5 x'Hx + q'x   s.t.   lo <= x <= hi

``H`` is ``(n, n)``, symmetric positive definite (on every principal submatrix the
method meets). A bound may be infinite; ``lo = hi`` fixes a variable. The state of one
problem lives in two flat arrays, so that a call from Python unboxes few arguments:

``F`` (float64)
    header ``kkt_tol, dual_tol, kkt_violation, gap_bound`` | ``H`` (n*n, row-major) |
    ``q`` (n) | ``lo`` (n) | ``hi`` (n) | ``x`` (n) | ``g`` (n, the gradient
    ``Hx + q`` of the answer) | ``L`` (n*n, Cholesky factor) | scratch (n*n + 4n)
``iw`` (int64)
    header ``n, max_iter, warm, status, iterations, spare`` | ``state`` (n) |
    scratch (2n)

``state[i]``: 0 free, 1 at its lower bound, 2 at its upper bound, 3 fixed (``lo = hi``).

Method
------
A feasible primal active-set method (Nocedal and Wright, *Numerical Optimization*,
algorithm 16.3) with the box as its only constraints. The start is the previous
call's active set (``warm = 1``), each variable put back at the bound its state names
or, when free, clipped into the box; cold, every variable starts at the point of the
box nearest 0 and those on a bound start active. Each iteration minimises the
quadratic over the free variables with the others held at their bounds (a Cholesky
factorisation of ``H_FF``, one step of iterative refinement), then moves towards that
minimiser as far as the box allows: a variable that blocks the step becomes active
at its bound. At the minimiser itself, the active variable whose gradient has the
wrong sign by most (beyond ``dual_tol`` times the gradient's scale) is freed; when
none has, the point is the optimum.

The answer is then checked from scratch: ``x`` within the box, and the KKT
conditions of the box QP with the gradient ``g = Hx + q`` computed anew: ``|g_i| <=
kkt_tol * s`` on free variables, ``g_i >= -kkt_tol * s`` at a lower bound, ``g_i <=
kkt_tol * s`` at an upper one (``s = max_i (|q_i| + sum_j |H_ij x_j|)``, the scale of
the gradient's terms). Only an answer that passes is :data:`OPTIMAL`; for it
``gap_bound = sum_i |KKT violation of i| * (hi_i - lo_i)`` bounds the objective above
the least (convexity). Every other outcome (the iteration bound, a pivot of the
factorisation that is not positive, a NaN or an infinite cost) is reported as such
and proves nothing.
"""

from __future__ import annotations

import numpy as np

from .jitcache import njit

#: Status codes returned by :func:`solve` (and stored in ``iw``).
OPTIMAL = 0
ITERATION_LIMIT = 1
SINGULAR = 2
NOT_PROVEN = 3
BAD_INPUT = 4

#: Header sizes of ``F`` and ``iw``.
HF = 4
HI = 6

FREE = 0
AT_LOWER = 1
AT_UPPER = 2
FIXED = 3


def layout(n: int) -> dict[str, tuple[int, int]]:
    """Where each piece of a problem with ``n`` variables lives.

    Returns
    -------
    dict
        ``name -> (start, stop)`` in ``F`` (``H q lo hi x g L``, and ``"F"`` for its
        size) or in ``iw`` (``state free``, and ``"iw"``).
    """
    out: dict[str, tuple[int, int]] = {}
    at = HF
    for name, size in (
        ("H", n * n),
        ("q", n),
        ("lo", n),
        ("hi", n),
        ("x", n),
        ("g", n),
        ("L", n * n),
        ("A", n * n),
        ("z", n),
        ("r", n),
        ("y", n),
        ("b", n),
    ):
        out[name] = (at, at + size)
        at += size
    out["F"] = (0, at)
    at = HI
    for name, size in (("state", n), ("free", n), ("active", n)):
        out[name] = (at, at + size)
        at += size
    out["iw"] = (0, at)
    return out


@njit(cache=True, nogil=True)
def _start(F, iw, n, oq, olo, ohi, ox, os_):  # pragma: no cover - compiled
    """Put every variable back on its bound or in the box; False for a bad input."""
    warm = iw[2] != 0
    for i in range(n):
        lo = F[olo + i]
        hi = F[ohi + i]
        qi = F[oq + i]
        if not (lo <= hi) or lo == np.inf or hi == -np.inf or not (abs(qi) < np.inf):
            return False  # NaN, empty or unreachable bounds, NaN or infinite cost
        if lo == hi:
            iw[os_ + i] = FIXED
            F[ox + i] = lo
            continue
        s = iw[os_ + i] if warm else FREE
        xi = F[ox + i] if warm else 0.0
        if s == FIXED:  # fixed before, not now: from its lower bound
            s = AT_LOWER
        if s == AT_LOWER and lo == -np.inf or s == AT_UPPER and hi == np.inf:
            s = FREE
        if s == FREE:
            if not (xi == xi) or abs(xi) == np.inf:
                xi = 0.0
            if xi <= lo:
                xi = lo
                s = AT_LOWER if not warm else FREE
            elif xi >= hi:
                xi = hi
                s = AT_UPPER if not warm else FREE
        elif s == AT_LOWER:
            xi = lo
        else:
            xi = hi
        iw[os_ + i] = s
        F[ox + i] = xi
    return True


@njit(cache=True, nogil=True)
def _cholesky(A, L, k):  # pragma: no cover - compiled
    """``L L' = A`` (both ``k x k``, row-major); False at a pivot not positive."""
    for a in range(k):
        for b in range(a + 1):
            s = A[a * k + b]
            for c in range(b):
                s -= L[a * k + c] * L[b * k + c]
            if a == b:
                if not (s > 0.0):
                    return False
                L[a * k + a] = np.sqrt(s)
            else:
                L[a * k + b] = s / L[b * k + b]
    return True


@njit(cache=True, nogil=True)
def _chol_solve(L, k, v):  # pragma: no cover - compiled
    """``v <- (L L')^{-1} v`` for the first ``k`` entries of ``v``."""
    for a in range(k):
        s = v[a]
        for c in range(a):
            s -= L[a * k + c] * v[c]
        v[a] = s / L[a * k + a]
    for a in range(k - 1, -1, -1):
        s = v[a]
        for c in range(a + 1, k):
            s -= L[c * k + a] * v[c]
        v[a] = s / L[a * k + a]


@njit(cache=True, nogil=True)
def _quad(A, k, e):  # pragma: no cover - compiled
    """``e' A e`` for the first ``k`` entries of ``e``."""
    f = 0.0
    for a in range(k):
        s = 0.0
        for b in range(k):
            s += A[a * k + b] * e[b]
        f += e[a] * s
    return f


@njit(cache=True, nogil=True)
def _gradient(F, oH, oq, ox, og, n):  # pragma: no cover - compiled
    """``g = Hx + q`` into ``F``; returns the scale ``max_i (|q_i| + sum_j |H_ij x_j|)``."""
    scale = 0.0
    for i in range(n):
        s = F[oq + i]
        m = abs(s)
        row = oH + i * n
        for j in range(n):
            t = F[row + j] * F[ox + j]
            s += t
            m += abs(t)
        F[og + i] = s
        scale = max(scale, m)
    return scale


@njit(cache=True, nogil=True)
def _kkt(F, iw, n, olo, ohi, ox, og, os_, scale):  # pragma: no cover - compiled
    """The KKT check of the answer; writes the largest violation and the gap bound."""
    tol = F[0] * scale
    worst = 0.0
    gap = 0.0
    ok = True
    for i in range(n):
        xi = F[ox + i]
        lo = F[olo + i]
        hi = F[ohi + i]
        if not (lo <= xi and xi <= hi):
            ok = False
            worst = np.inf
            continue
        g = F[og + i]
        s = iw[os_ + i]
        if s == FIXED:
            continue
        v = abs(g) if s == FREE else (max(-g, 0.0) if s == AT_LOWER else max(g, 0.0))
        if not (v <= tol):
            ok = False
        if v > 0.0:
            worst = max(worst, v)
            gap += v * (hi - lo)
    F[2] = worst
    F[3] = gap
    return ok


@njit(cache=True, nogil=True)
def _blocked(F, iw, olo, ohi, ox, os_, free, k, A, z, e, y, alpha, block, side):  # pragma: no cover - compiled
    """The step when the box blocks the way to ``z``: the better of two feasible points.

    The step to the first blocking bound (``alpha``; that variable becomes active) and
    the projection of ``z`` on the box (every variable ``z`` puts outside becomes
    active at the bound it crosses). Both move the free variables only, and ``z``
    minimises over them, so the objective above its value at ``z`` is
    ``0.5 e' H_FF e`` with ``e`` the move from ``z``: the smaller wins, often the
    projection, which makes many active-set changes at once.
    """
    alpha = max(alpha, 0.0)
    for a in range(k):
        i = free[a]
        e[a] = min(max(z[a], F[olo + i]), F[ohi + i]) - z[a]
    f_proj = _quad(A, k, e)
    for a in range(k):
        i = free[a]
        xi = F[ox + i] + alpha * (z[a] - F[ox + i])
        y[a] = min(max(xi, F[olo + i]), F[ohi + i])
    i = free[block]
    y[block] = F[olo + i] if side == AT_LOWER else F[ohi + i]
    for a in range(k):
        e[a] = y[a] - z[a]
    if not (f_proj < _quad(A, k, e)):
        for a in range(k):
            F[ox + free[a]] = y[a]
        iw[os_ + i] = side
        return
    for a in range(k):
        i = free[a]
        if z[a] < F[olo + i]:
            F[ox + i] = F[olo + i]
            iw[os_ + i] = AT_LOWER
        elif z[a] > F[ohi + i]:
            F[ox + i] = F[ohi + i]
            iw[os_ + i] = AT_UPPER
        else:
            F[ox + i] = z[a]


@njit(cache=True, nogil=True)
def _face_minimiser(F, n, oH, oq, ox, free, k, act, na, A, L, b, z, r):  # pragma: no cover - compiled
    """``z``: the minimiser over the free variables, the others held; False if singular.

    ``H_FF z = -(q_F + H_FW x_W)`` by Cholesky (``A = H_FF``, ``L`` its factor, ``b``
    the right-hand side); :func:`_refine` polishes the one the method stops at.
    """
    for a in range(k):
        i = free[a]
        row = oH + i * n
        for c in range(k):
            A[a * k + c] = F[row + free[c]]
        s = F[oq + i]
        for c in range(na):
            j = act[c]
            s += F[row + j] * F[ox + j]
        b[a] = -s
        z[a] = -s
    if not _cholesky(A, L, k):
        return False
    _chol_solve(L, k, z)
    return True


@njit(cache=True, nogil=True)
def _refine(k, A, L, b, z, r):  # pragma: no cover - compiled
    """One step of iterative refinement of ``A z = b``: ``z`` to round-off."""
    for a in range(k):
        s = b[a]
        for c in range(k):
            s -= A[a * k + c] * z[c]
        r[a] = s
    _chol_solve(L, k, r)
    for a in range(k):
        z[a] += r[a]


@njit(cache=True, nogil=True)
def solve(F, iw):  # pragma: no cover - compiled
    """Solve the problem held in ``F`` and ``iw``; returns (and stores) a status code.

    ``x`` (in ``F``) is the answer, ``g`` its gradient; ``iw[4]`` the iterations. On
    return ``iw[2] = 1``: the active set is the next call's warm start, whatever the
    status (the start puts every variable back in the box).
    """
    n = iw[0]
    max_iter = iw[1]
    oH = HF
    oq = oH + n * n
    olo = oq + n
    ohi = olo + n
    ox = ohi + n
    og = ox + n
    oL = og + n
    oA = oL + n * n
    oz = oA + n * n
    L = F[oL:oA]
    A = F[oA:oz]
    z = F[oz : oz + n]
    r = F[oz + n : oz + 2 * n]
    y = F[oz + 2 * n : oz + 3 * n]
    b = F[oz + 3 * n : oz + 4 * n]
    os_ = HI
    free = iw[HI + n : HI + 2 * n]
    act = iw[HI + 2 * n : HI + 3 * n]
    iw[4] = 0
    F[2] = np.nan
    F[3] = np.nan
    if not _start(F, iw, n, oq, olo, ohi, ox, os_):
        iw[2] = 0
        iw[3] = BAD_INPUT
        return BAD_INPUT
    iw[2] = 1
    status = ITERATION_LIMIT
    for it in range(max_iter):
        iw[4] = it + 1
        k = 0
        na = 0
        for i in range(n):
            if iw[os_ + i] == FREE:
                free[k] = i
                k += 1
            else:
                act[na] = i
                na += 1
        if k > 0:
            if not _face_minimiser(F, n, oH, oq, ox, free, k, act, na, A, L, b, z, r):
                status = SINGULAR
                break
            # the step towards it, as far as the box allows
            alpha = 1.0
            block = -1
            side = FREE
            for a in range(k):
                i = free[a]
                xi = F[ox + i]
                za = z[a]
                if not (za == za):
                    alpha = -1.0
                    break
                if za < F[olo + i]:
                    t = (F[olo + i] - xi) / (za - xi)
                    if t < alpha:
                        alpha, block, side = t, a, AT_LOWER
                elif za > F[ohi + i]:
                    t = (F[ohi + i] - xi) / (za - xi)
                    if t < alpha:
                        alpha, block, side = t, a, AT_UPPER
            if alpha < 0.0:
                status = SINGULAR
                break
            if block >= 0:
                _blocked(F, iw, olo, ohi, ox, os_, free, k, A, z, r, y, alpha, block, side)
                continue
            _refine(k, A, L, b, z, r)
            for a in range(k):  # the refined point, in the box (round-off aside)
                i = free[a]
                F[ox + i] = min(max(z[a], F[olo + i]), F[ohi + i])
        # at the minimiser over the free variables: free every active variable whose
        # multiplier (its gradient) has the wrong sign
        released = 0
        for c in range(na):
            i = act[c]
            st = iw[os_ + i]
            if st == FIXED:
                continue
            row = oH + i * n
            g = F[oq + i]
            m = abs(g)
            for j in range(n):
                t = F[row + j] * F[ox + j]
                g += t
                m += abs(t)
            if st == AT_LOWER and -g > F[1] * m or st == AT_UPPER and g > F[1] * m:
                iw[os_ + i] = FREE
                released += 1
        if released == 0:
            scale = _gradient(F, oH, oq, ox, og, n)
            status = OPTIMAL if _kkt(F, iw, n, olo, ohi, ox, og, os_, scale) else NOT_PROVEN
            break
    iw[3] = status
    return status

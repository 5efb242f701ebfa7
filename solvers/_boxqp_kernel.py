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

#: At the start, a bound whose gradient points into the box by more than this
#: fraction of the scale of its terms is freed at once (a new demand far from the last
#: one; a near one keeps the last active set).
PRE = 1e-1

#: Row updates of the factor after which it is computed anew.
REFACTOR = 64

#: Header sizes of ``F`` and ``iw``.
HF = 4
HI = 8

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
        ("z", n),
        ("r", n),
        ("y", n),
        ("b", n),
    ):
        out[name] = (at, at + size)
        at += size
    out["F"] = (0, at)
    at = HI
    for name, size in (("state", n), ("order", n), ("active", n), ("position", n)):
        out[name] = (at, at + size)
        at += size
    out["iw"] = (0, at)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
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
        if (s == AT_LOWER and lo == -np.inf) or (s == AT_UPPER and hi == np.inf):
            s = FREE
        if s == FREE:
            if xi != xi or abs(xi) == np.inf:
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


@njit(cache=True, nogil=True, error_model="numpy")
def _refactor(H, n, L, ford, pos, k):  # pragma: no cover - compiled
    """``L L' = H_FF`` for the variables ``ford[:k]`` (rows of ``L`` with stride ``n``).

    False at a pivot that is not positive.
    """
    for a in range(k):
        ia = ford[a]
        pos[ia] = a
        for b in range(a + 1):
            s = H[ia * n + ford[b]]
            for c in range(b):
                s -= L[a * n + c] * L[b * n + c]
            if a == b:
                if not (s > 0.0):
                    return False
                L[a * n + a] = np.sqrt(s)
            else:
                L[a * n + b] = s / L[b * n + b]
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _append(H, n, L, ford, pos, k, j):  # pragma: no cover - compiled
    """Add variable ``j`` as row ``k`` of the factor; False when its pivot is not positive."""
    row = k * n
    s2 = H[j * n + j]
    for a in range(k):
        s = H[ford[a] * n + j]
        for c in range(a):
            s -= L[a * n + c] * L[row + c]
        v = s / L[a * n + a]
        L[row + a] = v
        s2 -= v * v
    if not (s2 > 0.0):
        return False
    L[row + k] = np.sqrt(s2)
    ford[k] = j
    pos[j] = k
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _delete(n, L, ford, pos, k, p):  # pragma: no cover - compiled
    """Remove row ``p`` of the ``k``-row factor (Givens rotations restore its shape)."""
    pos[ford[p]] = -1
    for r in range(p, k - 1):
        ford[r] = ford[r + 1]
        pos[ford[r]] = r
        for c in range(r + 2):
            L[r * n + c] = L[(r + 1) * n + c]
    for r in range(p, k - 1):
        a = L[r * n + r]
        b = L[r * n + r + 1]
        h = np.sqrt(a * a + b * b)
        c = a / h
        s = b / h
        for i in range(r, k - 1):
            u = L[i * n + r]
            v = L[i * n + r + 1]
            L[i * n + r] = c * u + s * v
            L[i * n + r + 1] = c * v - s * u
        L[r * n + r + 1] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _factor(iw, H, n, L, ford, pos, os_, anew):  # pragma: no cover - compiled
    """Bring the factor to the free variables; their number, or -1 when singular.

    The factor of the previous iteration (or call) is updated, a row per variable
    that left or joined the free set, unless that is more work than a new one or
    ``REFACTOR`` updates were made since the last new one. With ``anew`` the factor
    is the one a new factorisation in index order gives (``iw[7] = 1`` says it is),
    so that the answer depends on the final active set alone, not on the history.
    """
    k = iw[5]
    out = 0
    for a in range(k):
        if iw[os_ + ford[a]] != FREE:
            out += 1
    new = 0
    for i in range(n):
        if iw[os_ + i] == FREE and pos[i] < 0:
            new += 1
    if out + new == 0 and (iw[7] == 1 or not anew):
        return k
    if not anew and 3 * (out + new) <= k + 2 and iw[6] + out + new <= REFACTOR:
        for a in range(k - 1, -1, -1):
            if iw[os_ + ford[a]] != FREE:
                _delete(n, L, ford, pos, k, a)
                k -= 1
                iw[7] = 0
        ok = True
        for i in range(n):
            if iw[os_ + i] == FREE and pos[i] < 0:
                if k > 0 and i < ford[k - 1]:
                    iw[7] = 0  # out of index order: not the factor a new one would be
                if not _append(H, n, L, ford, pos, k, i):
                    ok = False
                    break
                k += 1
        if ok:
            iw[5] = k
            iw[6] += out + new
            return k
    for i in range(n):  # a new factor, in index order
        pos[i] = -1
    k = 0
    for i in range(n):
        if iw[os_ + i] == FREE:
            ford[k] = i
            k += 1
    iw[6] = 0
    iw[7] = 1
    if not _refactor(H, n, L, ford, pos, k):
        for i in range(n):
            pos[i] = -1
        iw[5] = 0
        return -1
    iw[5] = k
    return k


@njit(cache=True, nogil=True, error_model="numpy")
def _chol_solve(L, n, k, v):  # pragma: no cover - compiled
    """``v <- (L L')^{-1} v`` for the first ``k`` entries of ``v``."""
    for a in range(k):
        s = v[a]
        for c in range(a):
            s -= L[a * n + c] * v[c]
        v[a] = s / L[a * n + a]
    for a in range(k - 1, -1, -1):
        s = v[a]
        for c in range(a + 1, k):
            s -= L[c * n + a] * v[c]
        v[a] = s / L[a * n + a]


@njit(cache=True, nogil=True, error_model="numpy")
def _quad(H, n, free, k, e):  # pragma: no cover - compiled
    """``e' H_FF e`` for the first ``k`` entries of ``e`` (variables ``free``)."""
    f = 0.0
    for a in range(k):
        if e[a] == 0.0:
            continue
        row = free[a] * n
        s = 0.0
        for b in range(k):
            s += H[row + free[b]] * e[b]
        f += e[a] * s
    return f


@njit(cache=True, nogil=True, error_model="numpy")
def _gradient(F, oH, oq, ox, og, n, m):  # pragma: no cover - compiled
    """``g = Hx + q`` into ``F`` and the scale of each row's terms into ``m``.

    ``m_i = |q_i| + sum_j |H_ij x_j|``; returns the largest.
    """
    scale = 0.0
    for i in range(n):
        s = F[oq + i]
        mi = abs(s)
        row = oH + i * n
        for j in range(n):
            t = F[row + j] * F[ox + j]
            s += t
            mi += abs(t)
        F[og + i] = s
        m[i] = mi
        scale = max(scale, mi)
    return scale


@njit(cache=True, nogil=True, error_model="numpy")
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


@njit(cache=True, nogil=True, error_model="numpy")
def _blocked(
    F, iw, H, n, olo, ohi, ox, os_, free, k, z, e, y, alpha, block, side
):  # pragma: no cover - compiled
    """The step when the box blocks the way to ``z``: the better of two feasible points.

    The step to the first blocking bound (``alpha``; that variable becomes active) and
    the projection of ``z`` on the box (every variable ``z`` puts outside becomes
    active at the bound it crosses). Both move the free variables only, and ``z``
    minimises over them, so the objective above its value at ``z`` is
    ``0.5 e' H_FF e`` with ``e`` the move from ``z``: the smaller wins, often the
    projection, which makes many active-set changes at once. True for the projection.
    """
    alpha = max(alpha, 0.0)
    for a in range(k):
        i = free[a]
        e[a] = min(max(z[a], F[olo + i]), F[ohi + i]) - z[a]
    f_proj = _quad(H, n, free, k, e)
    for a in range(k):
        i = free[a]
        xi = F[ox + i] + alpha * (z[a] - F[ox + i])
        y[a] = min(max(xi, F[olo + i]), F[ohi + i])
    j = free[block]
    y[block] = F[olo + j] if side == AT_LOWER else F[ohi + j]
    for a in range(k):
        e[a] = y[a] - z[a]
    if not (f_proj < _quad(H, n, free, k, e)):
        for a in range(k):
            F[ox + free[a]] = y[a]
        iw[os_ + j] = side
        return False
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
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _release(F, iw, n, oH, oq, ox, os_, act, na, tol):  # pragma: no cover - compiled
    """Free each of the variables ``act`` whose gradient points into the box.

    That is, beyond ``tol`` times the scale of its terms; at the minimiser over the
    free variables these gradients are the bounds' multipliers. Returns how many.
    """
    released = 0
    for c in range(na):
        i = act[c]
        st = iw[os_ + i]
        if st in (FIXED, FREE):
            continue
        row = oH + i * n
        g = F[oq + i]
        m = abs(g)
        for j in range(n):
            t = F[row + j] * F[ox + j]
            g += t
            m += abs(t)
        if (st == AT_LOWER and -g > tol * m) or (st == AT_UPPER and g > tol * m):
            iw[os_ + i] = FREE
            released += 1
    return released


@njit(cache=True, nogil=True, error_model="numpy")
def _face_minimiser(F, H, n, oq, ox, free, k, act, na, L, b, z):  # pragma: no cover - compiled
    """``z``: the minimiser over the free variables ``free[:k]``, the others held.

    ``H_FF z = b = -(q_F + H_FW x_W)`` with the factor ``L``.
    """
    for a in range(k):
        row = free[a] * n
        s = F[oq + free[a]]
        for c in range(na):
            j = act[c]
            s += H[row + j] * F[ox + j]
        b[a] = -s
        z[a] = -s
    _chol_solve(L, n, k, z)


@njit(cache=True, nogil=True, error_model="numpy")
def _refine(H, n, free, k, L, b, z, r):  # pragma: no cover - compiled
    """One step of iterative refinement of ``H_FF z = b``: ``z`` to round-off."""
    for a in range(k):
        row = free[a] * n
        s = b[a]
        for c in range(k):
            s -= H[row + free[c]] * z[c]
        r[a] = s
    _chol_solve(L, n, k, r)
    for a in range(k):
        z[a] += r[a]


@njit(cache=True, nogil=True, error_model="numpy")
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
    oz = oL + n * n
    H = F[oH:oq]
    L = F[oL:oz]
    z = F[oz : oz + n]
    r = F[oz + n : oz + 2 * n]
    y = F[oz + 2 * n : oz + 3 * n]
    b = F[oz + 3 * n : oz + 4 * n]
    os_ = HI
    ford = iw[HI + n : HI + 2 * n]
    act = iw[HI + 2 * n : HI + 3 * n]
    pos = iw[HI + 3 * n : HI + 4 * n]
    iw[4] = 0
    F[2] = np.nan
    F[3] = np.nan
    if not _start(F, iw, n, oq, olo, ohi, ox, os_):
        iw[2] = 0
        iw[3] = BAD_INPUT
        return BAD_INPUT
    iw[2] = 1
    na = 0
    for i in range(n):
        if iw[os_ + i] != FREE:
            act[na] = i
            na += 1
    # a bound whose gradient points well into the box at the start is freed at once
    _release(F, iw, n, oH, oq, ox, os_, act, na, PRE)
    status = ITERATION_LIMIT
    polish = False
    for it in range(max_iter):
        iw[4] = it + 1
        na = 0
        for i in range(n):
            if iw[os_ + i] != FREE:
                act[na] = i
                na += 1
        k = _factor(iw, H, n, L, ford, pos, os_, polish)
        if k < 0:
            status = SINGULAR
            break
        if k > 0:
            _face_minimiser(F, H, n, oq, ox, ford, k, act, na, L, b, z)
            # the step towards it, as far as the box allows
            alpha = 1.0
            block = -1
            side = FREE
            for a in range(k):
                i = ford[a]
                xi = F[ox + i]
                za = z[a]
                if za != za:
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
                _blocked(F, iw, H, n, olo, ohi, ox, os_, ford, k, z, r, y, alpha, block, side)
                continue
            _refine(H, n, ford, k, L, b, z, r)
            for a in range(k):  # the refined point, in the box (round-off aside)
                i = ford[a]
                F[ox + i] = min(max(z[a], F[olo + i]), F[ohi + i])
        # at the minimiser over the free variables: free every active variable whose
        # multiplier (its gradient, computed anew) has the wrong sign; else the check
        scale = _gradient(F, oH, oq, ox, og, n, y)
        released = 0
        for c in range(na):
            i = act[c]
            st = iw[os_ + i]
            g = F[og + i]
            if (st == AT_LOWER and -g > F[1] * y[i]) or (st == AT_UPPER and g > F[1] * y[i]):
                iw[os_ + i] = FREE
                released += 1
        if released == 0:
            if iw[7] == 0 and not polish and k > 0:
                polish = True  # once more on a new factor: the answer of this active set
                continue
            status = OPTIMAL if _kkt(F, iw, n, olo, ohi, ox, og, os_, scale) else NOT_PROVEN
            break
        polish = False
    iw[3] = status
    return status

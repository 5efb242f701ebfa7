r"""Compiled steps of the KKT polish (numba): active-set steps and the certificate.

This module imports numba at import time; it is imported when a
:class:`~thrustalloc.solvers.polish.KktPolish` is built. The QP is
``min 0.5 x'Px + q'x`` with ``A x = b`` (``m`` rows, possibly none) and
``lb <= x <= ub``; ``lower``/``upper`` (booleans) are the bounds held. Every solve is
the dense KKT system of the free variables and the rows, by Gaussian elimination with
partial pivoting (a zero pivot: no answer).

The certificate's ``L = P x + q + A'y`` is summed by the compensated dot product of
Ogita, Rump and Oishi (``Dot2``, error-free products by Dekker's split): the result is
as accurate as if computed in twice the working precision, with the error bound
``2 u |L_i| + 2 gamma_N^2 sum |terms|`` (``gamma_N = N u / (1 - N u)``), which the
certificate adds to its violations.
"""

from __future__ import annotations

import numpy as np

from .jitcache import njit

_U = np.finfo(np.float64).eps / 2  # unit round-off
_SPLIT = 134217729.0  # 2^27 + 1, Dekker's splitter
_TINY = 1e-290  # covers underflow of the error-free products


@njit()
def _eliminate(K, sol):
    """Solve ``K[:, :-1] sol = K[:, -1]`` by Gaussian elimination with partial pivoting.

    ``K`` is overwritten; False on a zero pivot or a non-finite answer.
    """
    size = K.shape[0]
    for col in range(size):  # elimination with partial pivoting
        piv = col
        for r in range(col + 1, size):
            if abs(K[r, col]) > abs(K[piv, col]):
                piv = r
        if K[piv, col] == 0.0:
            return False
        if piv != col:
            for c in range(col, size + 1):
                K[col, c], K[piv, c] = K[piv, c], K[col, c]
        for r in range(col + 1, size):
            f = K[r, col] / K[col, col]
            if f != 0.0:
                for c in range(col, size + 1):
                    K[r, c] -= f * K[col, c]
    for r in range(size - 1, -1, -1):
        s = K[r, size]
        for c in range(r + 1, size):
            s -= K[r, c] * sol[c]
        sol[r] = s / K[r, r]
        if not np.isfinite(sol[r]):
            return False
    return True


@njit()
def _solve_held(P, q, A, b, lower, upper, z, y):
    """Minimiser with the held bounds at ``z``'s values, the others free; False if singular."""
    n, m = P.shape[0], A.shape[0]
    free = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        if not (lower[i] or upper[i]):
            free[k] = i
            k += 1
        elif not np.isfinite(z[i]):
            return False
    size = k + m
    K = np.zeros((size, size + 1))  # the system, right-hand side last
    for a in range(k):
        i = free[a]
        for c in range(k):
            K[a, c] = P[i, free[c]]
        for r in range(m):
            K[a, k + r] = A[r, i]
            K[k + r, a] = A[r, i]
        s = -q[i]
        for j in range(n):
            if lower[j] or upper[j]:
                s -= P[i, j] * z[j]
        K[a, size] = s
    for r in range(m):
        s = b[r]
        for j in range(n):
            if lower[j] or upper[j]:
                s -= A[r, j] * z[j]
        K[k + r, size] = s
    sol = np.empty(size)
    if not _eliminate(K, sol):
        return False
    for a in range(k):
        z[free[a]] = sol[a]
    for r in range(m):
        y[r] = sol[k + r]
    return True


@njit()
def _gradient(P, q, A, z, y, L):
    """``L = P z + q + A'y`` in plain double precision (the active-set tests)."""
    n, m = P.shape[0], A.shape[0]
    for i in range(n):
        s = q[i]
        for j in range(n):
            s += P[i, j] * z[j]
        for r in range(m):
            s += A[r, i] * y[r]
        L[i] = s


@njit()
def _next_sets(z, L, lb, ub, c, lower, upper, active):
    """New sets in place: ``lam + c (lb - z) > 0`` lower, ``lam + c (ub - z) < 0`` upper.

    ``lam`` is ``L`` on the variables in ``active``, 0 elsewhere. Returns whether the
    sets changed.
    """
    changed = False
    for i in range(z.shape[0]):
        lam = L[i] if active[i] else 0.0
        lo = lb[i] == ub[i] or lam + c * (lb[i] - z[i]) > 0
        up = (not lo) and lam + c * (ub[i] - z[i]) < 0
        if lo != lower[i] or up != upper[i]:
            changed = True
        lower[i], upper[i] = lo, up
    return changed


@njit()
def dual_steps(P, q, A, b, lb, ub, x, L, c, max_steps, z, y, lower, upper):
    """Primal-dual active-set steps from the sets guessed at ``x`` with gradient ``L``.

    Writes the answer (within the bounds) to ``z``, ``y``; returns whether the sets
    settled within ``max_steps``.
    """
    n = x.shape[0]
    active = np.ones(n, dtype=np.bool_)
    _next_sets(x, L, lb, ub, c, lower, upper, active)
    for _ in range(max_steps):
        for i in range(n):
            z[i] = lb[i] if lower[i] else (ub[i] if upper[i] else 0.0)
        if not _solve_held(P, q, A, b, lower, upper, z, y):
            return False
        _gradient(P, q, A, z, y, L)
        for i in range(n):
            active[i] = lower[i] or upper[i]
        if not _next_sets(z, L, lb, ub, c, lower, upper, active):
            for i in range(n):
                z[i] = min(max(z[i], lb[i]), ub[i])
            return True
    return False


@njit()
def primal_steps(P, q, A, b, lb, ub, x, max_steps, z, y, lower, upper):
    """Primal active-set steps from ``x`` (within the bounds, meeting the rows).

    Each step lowers the cost: a blocked step holds the blocking bound, a full one
    releases the held bound whose multiplier has the wrong sign. Writes the answer to
    ``z``, ``y``; returns whether it was reached within ``max_steps``.
    """
    n = x.shape[0]
    cur = x.copy()
    L = np.empty(n)
    for i in range(n):
        lower[i] = cur[i] <= lb[i] or lb[i] == ub[i]
        upper[i] = (not lower[i]) and cur[i] >= ub[i]
        cur[i] = lb[i] if lower[i] else (ub[i] if upper[i] else cur[i])
    for _ in range(max_steps):
        z[:] = cur
        if not _solve_held(P, q, A, b, lower, upper, z, y):
            return False
        j, room = -1, 1.0
        for i in range(n):
            if lower[i] or upper[i]:
                continue
            d = z[i] - cur[i]
            if d < 0 and (lb[i] - cur[i]) / d < room:
                j, room = i, (lb[i] - cur[i]) / d
            elif d > 0 and (ub[i] - cur[i]) / d < room:
                j, room = i, (ub[i] - cur[i]) / d
        if j >= 0:  # a bound blocks the step: hold it
            hit_lower = z[j] < cur[j]
            for i in range(n):
                cur[i] += room * (z[i] - cur[i])
            cur[j] = lb[j] if hit_lower else ub[j]
            lower[j], upper[j] = hit_lower, not hit_lower
            continue
        cur[:] = z
        _gradient(P, q, A, cur, y, L)
        k, worst = -1, 0.0
        for i in range(n):
            wrong = -L[i] if (lower[i] and lb[i] < ub[i]) else (L[i] if upper[i] else 0.0)
            if wrong > worst:
                k, worst = i, wrong
        if k < 0:
            return True
        lower[k] = upper[k] = False  # release the bound whose multiplier is wrong
    return False


@njit()
def _two_prod(a, b):
    p = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    return p, al * bl - (((p - ah * bh) - al * bh) - ah * bl)


@njit()
def _two_sum(a, b):
    s = a + b
    t = s - a
    return s, (a - (s - t)) + (b - t)


@njit()
def certify(P, q, A, b, lb, ub, x, y, mu, row_tol):
    """Proven bound on ``|x - x*|_2`` (``inf`` off the bounds or the rows, or ``mu <= 0``)."""
    n, m = P.shape[0], A.shape[0]
    if not mu > 0:
        return np.inf
    for i in range(n):
        if not (lb[i] <= x[i] <= ub[i]):
            return np.inf
    if m:
        big = 1.0
        for r in range(m):
            big = max(big, abs(b[r]))
        for r in range(m):
            s = -b[r]
            for j in range(n):
                s += A[r, j] * x[j]
            if abs(s) > row_tol * big:
                return np.inf
    terms = n + m + 1
    gamma = terms * _U / (1 - terms * _U)
    total = 0.0
    for i in range(n):
        p, comp = q[i], 0.0
        size = abs(q[i])
        for j in range(n):
            h, r = _two_prod(P[i, j], x[j])
            p, e = _two_sum(p, h)
            comp += e + r
            size += abs(P[i, j] * x[j])
        for k in range(m):
            h, r = _two_prod(A[k, i], y[k])
            p, e = _two_sum(p, h)
            comp += e + r
            size += abs(A[k, i] * y[k])
        L = p + comp
        err = 2 * _U * abs(L) + 2 * gamma * gamma * size + terms * _TINY
        if lb[i] == ub[i]:
            v = 0.0
        elif x[i] <= lb[i]:
            v = max(0.0, err - L)  # the true L_i may be below 0
        elif x[i] >= ub[i]:
            v = max(0.0, L + err)
        else:
            v = abs(L) + err
        total += v * v
    return np.sqrt(total) / mu


@njit()
def limit(lb, ub, tol):
    """The accepted bound: ``tol`` times ``max(1, largest finite |bound|)``."""
    big = 1.0
    for i in range(lb.shape[0]):
        if np.isfinite(lb[i]):
            big = max(big, abs(lb[i]))
        if np.isfinite(ub[i]):
            big = max(big, abs(ub[i]))
    return tol * big


@njit()
def polish(P, q, A, b, lb, ub, x, L, c, max_steps, mu, row_tol, tol, z, y):
    """The whole polish in one call: dual steps, else primal steps, each then certified.

    ``L`` is the gradient at ``x`` for the first guess, with the rows' multipliers
    fitted (overwritten; without rows it is computed here). Writes the answer to ``z``,
    ``y``; returns ``(bound, accepted)``.
    """
    n = x.shape[0]
    if A.shape[0] == 0:
        _gradient(P, q, A, x, y, L)
    lower, upper = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
    accept = limit(lb, ub, tol)
    bound = np.inf
    if dual_steps(P, q, A, b, lb, ub, x, L, c, max_steps, z, y, lower, upper):
        bound = certify(P, q, A, b, lb, ub, z, y, mu, row_tol)
        if bound <= accept:
            return bound, True
    start = np.empty(n)
    for i in range(n):
        start[i] = min(max(x[i], lb[i]), ub[i])
    if primal_steps(P, q, A, b, lb, ub, start, 3 * n + 10, z, y, lower, upper):
        bound = certify(P, q, A, b, lb, ub, z, y, mu, row_tol)
        if bound <= accept:
            return bound, True
    return bound, False

r"""Compiled bounded-variable dual simplex for small dense LPs (numba).

This module imports numba at import time; it is imported only when a problem is
prepared on the ``simplex`` backend (:mod:`thrustalloc.solvers.dualsimplex_`).

Standard form solved here::

    min c'x   s.t.   A x = b,   lb <= x <= ub

``A`` is ``(m, N)``, dense, with full row rank; a variable may have one infinite
bound but not two. The state of one problem lives in two flat arrays, so that a call
from Python unboxes few arguments:

``F`` (float64)
    header ``primal_tol, dual_tol, objective, spare`` | ``c`` (N) | ``lb`` (N) |
    ``ub`` (N) | ``b`` (m) | ``x`` (N) | ``B^{-1}`` (m*m) | ``d`` (N, reduced costs) |
    ``A`` (m*N, row-major) | scratch (N + 5m)
``iw`` (int64)
    header ``m, N, max_iter, basis valid, status, iterations, duals valid, pivots
    since the last refactorisation`` |
    ``basis`` (m) | ``state`` (N) | ``cold`` (m, the crash basis) | scratch (2N)

The small helpers are inlined where they are called (``inline="always"``): fewer
array views passed between functions, whose reference counts numba keeps with atomic
operations.

``state[j]``: 0 basic, 1 at its lower bound, 2 at its upper bound, 3 at an artificial
lower bound (``ub - big``, when ``lb = -inf``), 4 at an artificial upper bound
(``lb + big``, when ``ub = +inf``).

Method
------
A basis with every nonbasic variable at the bound the sign of its reduced cost asks
for is dual feasible whatever ``b`` and the bound values, so the previous call's
optimal basis is the warm start of the next: a few dual pivots per call. Where the
sign asks for an infinite bound the variable sits at an artificial bound ``big`` away;
an optimum is accepted only when no variable is left there. Each pivot: leaving row
by dual steepest edge (exact weights, ``m`` is small), the pivot row in ``O(m N)``, a
bound-flipping ratio test with Harris' two passes (boxed variables whose reduced cost
changes sign flip to their other bound instead of entering, so one pivot makes a long
dual step), an explicit ``B^{-1}`` updated in product form and refactorised every
:data:`REFACTOR` pivots and at the end of every solve. After :data:`BLAND_AFTER`
pivots in one call the rules become Bland's (smallest index, plain ratio test), which
cannot cycle. On the final basis, ``B^{-1}``, the basic values and the reduced costs
are recomputed from scratch; a reduced cost of the wrong sign beyond round-off flips
its variable and the pivots resume, so the answer returned is a vertex that is primal
and dual feasible to round-off: an exact optimum.

Infeasibility is certified by a row whose basic variable violates a bound that no
nonbasic variable can repair (dual unbounded); a verdict that depends on an
artificial bound is returned as :data:`UNCERTAIN` for the caller to hand elsewhere.
"""

from __future__ import annotations

import numpy as np

from .jitcache import njit

#: Status codes returned by :func:`simplex` (and stored in ``iw``).
OPTIMAL = 0
INFEASIBLE = 1
ITERATION_LIMIT = 2
SINGULAR = 3
UNCERTAIN = 4

#: Pivots between refactorisations of ``B^{-1}``.
REFACTOR = 24
#: Pivots in one call after which the pivoting rules become Bland's.
BLAND_AFTER = 200
#: Pivots after which the final basis of a solve is refactorised before the check.
POLISH_REFACTOR = 8
#: Polishing rounds (recompute, flip wrong-signed reduced costs, resume) per call.
POLISH_ROUNDS = 6

_INF = np.inf


#: Header sizes of ``F`` and ``iw``.
HF = 4
HI = 8


def layout(m: int, N: int) -> dict[str, tuple[int, int]]:
    """Where each piece of a problem with ``m`` rows and ``N`` columns lives.

    Returns
    -------
    dict
        ``name -> (start, stop)`` in ``F`` (``c lb ub b x Binv d A``, and ``"F"`` for
        its size) or in ``iw`` (``basis state cold``, and ``"iw"``).
    """
    out: dict[str, tuple[int, int]] = {}
    at = HF
    for name, size in (
        ("c", N),
        ("lb", N),
        ("ub", N),
        ("b", m),
        ("x", N),
        ("Binv", m * m),
        ("d", N),
        ("A", m * N),
        ("alpha", N),
        ("rho", m),
        ("col", m),
        ("w", m),
        ("r", m),
        ("y", m),
    ):
        out[name] = (at, at + size)
        at += size
    out["F"] = (0, at)
    at = HI
    for name, size in (("basis", m), ("state", N), ("cold", m), ("cand", N), ("flips", N)):
        out[name] = (at, at + size)
        at += size
    out["iw"] = (0, at)
    return out


@njit(cache=True, nogil=True)
def _factor(A, basis, m, Binv):  # pragma: no cover - compiled
    """``B^{-1}`` of the basis by Gauss-Jordan with partial pivoting; False if singular."""
    W = np.empty((m, 2 * m))
    for i in range(m):
        for k in range(m):
            W[i, k] = A[i, basis[k]]
            W[i, m + k] = 1.0 if i == k else 0.0
    for k in range(m):
        p = k
        best = abs(W[k, k])
        for i in range(k + 1, m):
            if abs(W[i, k]) > best:
                best = abs(W[i, k])
                p = i
        if best < 1e-11:
            return False
        if p != k:
            for jj in range(2 * m):
                t = W[k, jj]
                W[k, jj] = W[p, jj]
                W[p, jj] = t
        piv = 1.0 / W[k, k]
        for jj in range(2 * m):
            W[k, jj] *= piv
        for i in range(m):
            if i != k:
                f = W[i, k]
                if f != 0.0:
                    for jj in range(2 * m):
                        W[i, jj] -= f * W[k, jj]
    for i in range(m):
        for k in range(m):
            Binv[i, k] = W[i, m + k]
    return True


@njit(cache=True, nogil=True, inline="always")
def _duals(A, c, Binv, basis, state, d, m, N, y):  # pragma: no cover - compiled
    """Reduced costs ``d = c - A' B^{-T} c_B`` (zero on basic columns); ``y`` is scratch."""
    for i in range(m):
        y[i] = 0.0
    for k in range(m):
        cb = c[basis[k]]
        if cb != 0.0:
            for i in range(m):
                y[i] += cb * Binv[k, i]
    for j in range(N):
        if state[j] == 0:
            d[j] = 0.0
        else:
            s = c[j]
            for i in range(m):
                s -= A[i, j] * y[i]
            d[j] = s


@njit(cache=True, nogil=True, inline="always")
def _nonbasic_value(j, state, lb, ub, big):  # pragma: no cover - compiled
    s = state[j]
    if s == 1:
        return lb[j]
    if s == 2:
        return ub[j]
    if s == 3:
        return ub[j] - big
    return lb[j] + big


@njit(cache=True, nogil=True, inline="always")
def _primal(A, b, x, Binv, basis, state, lb, ub, big, m, N, r):  # pragma: no cover - compiled
    """Nonbasic values from their states, then ``x_B = B^{-1} (b - A_N x_N)`` (``r`` scratch)."""
    for i in range(m):
        r[i] = b[i]
    for j in range(N):
        if state[j] != 0:
            v = _nonbasic_value(j, state, lb, ub, big)
            x[j] = v
            if v != 0.0:
                for i in range(m):
                    r[i] -= A[i, j] * v
    for k in range(m):
        s = 0.0
        for i in range(m):
            s += Binv[k, i] * r[i]
        x[basis[k]] = s


@njit(cache=True, nogil=True, inline="always")
def _assign(state, d, lb, ub, N, dfix):  # pragma: no cover - compiled
    """Put each nonbasic variable at the bound its reduced cost asks for."""
    for j in range(N):
        s = state[j]
        if s == 0:
            continue
        lo = lb[j] > -_INF
        hi = ub[j] < _INF
        if lo and hi and lb[j] == ub[j]:
            state[j] = 1
        elif d[j] > dfix:
            state[j] = 1 if lo else 3
        elif d[j] < -dfix:
            state[j] = 2 if hi else 4
        elif s == 1 or s == 3:
            state[j] = 1 if lo else 2
        else:
            state[j] = 2 if hi else 1


@njit(cache=True, nogil=True, inline="always")
def _dd(j, state, d):  # pragma: no cover - compiled
    """Reduced cost of nonbasic ``j`` signed to be >= 0 when dual feasible, clipped at 0."""
    s = state[j]
    v = d[j] if (s == 1 or s == 3) else -d[j]
    return v if v > 0.0 else 0.0


@njit(cache=True, nogil=True, inline="always")
def _cold(basis, state, cold, m, N):  # pragma: no cover - compiled
    for j in range(N):
        state[j] = 1
    for k in range(m):
        basis[k] = cold[k]
        state[cold[k]] = 0


@njit(cache=True, nogil=True)
def simplex(F, iw):  # pragma: no cover - compiled
    """Solve the LP held in ``F``/``iw`` from the basis in ``iw`` (or the crash basis).

    Returns the status code; ``x``, the objective and the basis are left in ``F``/``iw``.
    """
    m = iw[0]
    N = iw[1]
    max_iter = iw[2]
    ptol = F[0]
    dtol = F[1]
    at = HF
    c = F[at : at + N]
    at += N
    lb = F[at : at + N]
    at += N
    ub = F[at : at + N]
    at += N
    b = F[at : at + m]
    at += m
    x = F[at : at + N]
    at += N
    Binv = F[at : at + m * m].reshape((m, m))
    at += m * m
    d = F[at : at + N]
    at += N
    A = F[at : at + m * N].reshape((m, N))
    at += m * N
    alpha = F[at : at + N]
    at += N
    rho = F[at : at + m]
    col = F[at + m : at + 2 * m]
    w = F[at + 2 * m : at + 3 * m]
    rsc = F[at + 3 * m : at + 4 * m]
    y = F[at + 4 * m : at + 5 * m]
    basis = iw[HI : HI + m]
    state = iw[HI + m : HI + m + N]
    cold = iw[HI + m + N : HI + 2 * m + N]
    cand = iw[HI + 2 * m + N : HI + 2 * m + 2 * N]
    flips = iw[HI + 2 * m + 2 * N : HI + 2 * m + 3 * N]

    big = 1.0
    cmax = 1.0
    for i in range(m):
        big = max(big, abs(b[i]))
    for j in range(N):
        if lb[j] > -_INF:
            big = max(big, abs(lb[j]))
        if ub[j] < _INF:
            big = max(big, abs(ub[j]))
        cmax = max(cmax, abs(c[j]))
    big *= 1e7
    dfix = 1e-12 * cmax  # wrong-signed reduced cost beyond round-off
    dharris = dtol * cmax  # Harris' tolerance

    if iw[3] == 0:
        # cold: the crash basis, factorised here; otherwise B^{-1} was refactorised
        # at the end of the previous solve and is still that of the basis in iw
        _cold(basis, state, cold, m, N)
        if not _factor(A, basis, m, Binv):
            iw[4] = SINGULAR
            return SINGULAR
        iw[3] = 1
        iw[6] = 0
        iw[7] = 0
    if iw[6] == 0:
        _duals(A, c, Binv, basis, state, d, m, N, y)
        iw[6] = 1
    _assign(state, d, lb, ub, N, dfix)
    _primal(A, b, x, Binv, basis, state, lb, ub, big, m, N, rsc)

    it = 0
    since = iw[7]  # pivots since B^{-1} was last refactorised
    rounds = 0
    fresh = True  # B^{-1}, d and x computed from scratch, no pivot since
    status = OPTIMAL
    while True:
        # ---- pricing: leaving row (dual steepest edge, exact weights) --------------
        r = -1
        bland = it >= BLAND_AFTER
        best = 0.0
        for k in range(m):
            j = basis[k]
            v = x[j]
            if v < lb[j] - ptol:
                viol = lb[j] - v
            elif v > ub[j] + ptol:
                viol = v - ub[j]
            else:
                continue
            if bland:
                if r < 0 or j < basis[r]:
                    r = k
                continue
            wr = 0.0
            for i in range(m):
                wr += Binv[k, i] * Binv[k, i]
            score = viol * viol / wr
            if score > best:
                best = score
                r = k
        if r < 0:
            # ---- candidate optimum: recompute from scratch and polish -------------
            if not fresh:
                # B^{-1} is refactorised once POLISH_REFACTOR pivots have updated it
                # (over calls); the reduced costs are recomputed from c either way
                if since >= POLISH_REFACTOR:
                    if not _factor(A, basis, m, Binv):
                        status = SINGULAR
                        break
                    since = 0
                _duals(A, c, Binv, basis, state, d, m, N, y)
            changed = False
            for j in range(N):
                s = state[j]
                if s == 0:
                    continue
                if s == 1 and d[j] < -dfix and lb[j] < ub[j]:
                    state[j] = 2 if ub[j] < _INF else 4
                    changed = True
                elif s == 2 and d[j] > dfix and lb[j] < ub[j]:
                    state[j] = 1 if lb[j] > -_INF else 3
                    changed = True
                elif s == 3:
                    if d[j] > dfix:
                        status = UNCERTAIN  # unbounded below, or big too small
                        break
                    state[j] = 2
                    changed = True
                elif s == 4:
                    if d[j] < -dfix:
                        status = UNCERTAIN
                        break
                    state[j] = 1
                    changed = True
            if status != OPTIMAL:
                break
            if fresh and not changed:
                break
            _primal(A, b, x, Binv, basis, state, lb, ub, big, m, N, rsc)
            fresh = True
            clean = True
            for k in range(m):
                j = basis[k]
                if x[j] < lb[j] - ptol or x[j] > ub[j] + ptol:
                    clean = False
            if clean and not changed:
                break
            rounds += 1
            if rounds > POLISH_ROUNDS:
                status = ITERATION_LIMIT
                break
            continue
        if it >= max_iter:
            status = ITERATION_LIMIT
            break
        it += 1
        p = basis[r]
        if x[p] < lb[p]:
            delta = x[p] - lb[p]
            target = lb[p]
            sigma = 1.0
        else:
            delta = x[p] - ub[p]
            target = ub[p]
            sigma = -1.0
        # ---- pivot row ------------------------------------------------------------
        for i in range(m):
            rho[i] = Binv[r, i]
        nc = 0
        for j in range(N):
            s = state[j]
            if s == 0:
                alpha[j] = 0.0
                continue
            a = 0.0
            for i in range(m):
                a += rho[i] * A[i, j]
            alpha[j] = a
            if lb[j] == ub[j]:
                continue
            sa = sigma * a
            if ((s == 1 or s == 3) and sa < -1e-11) or ((s == 2 or s == 4) and sa > 1e-11):
                cand[nc] = j
                nc += 1
        # ---- ratio test: bound flipping with Harris' two passes -------------------
        slope = abs(delta)
        nf = 0
        q = -1
        while nc > 0:
            k_best = -1
            if bland:
                tmin = _INF
                for k in range(nc):
                    j = cand[k]
                    t = _dd(j, state, d) / abs(alpha[j])
                    if t < tmin or (t == tmin and j < cand[k_best]):
                        tmin = t
                        k_best = k
                q = cand[k_best]
                break
            tmax = _INF
            for k in range(nc):
                j = cand[k]
                t = (_dd(j, state, d) + dharris) / abs(alpha[j])
                if t < tmax:
                    tmax = t
            amax = 0.0
            for k in range(nc):
                j = cand[k]
                aj = abs(alpha[j])
                if _dd(j, state, d) / aj <= tmax and aj > amax:
                    amax = aj
                    k_best = k
            j = cand[k_best]
            s = state[j]
            rng = ub[j] - lb[j] if (s == 1 or s == 2) else _INF
            drop = abs(alpha[j]) * rng
            if drop < slope:  # still infeasible past this breakpoint: flip, go on
                slope -= drop
                flips[nf] = j
                nf += 1
                nc -= 1
                cand[k_best] = cand[nc]
                continue
            q = j
            break
        if q < 0 and nf > 0 and slope <= ptol:
            # every candidate flipped and the row is then within tolerance: the last
            # breakpoint's variable enters (no infeasibility claim on round-off)
            nf -= 1
            q = flips[nf]
        if q < 0 and not fresh:
            # recompute before a verdict: the values may carry round-off of earlier
            # steps (an artificial bound is ``big`` away), then price again
            if since > 0:
                if not _factor(A, basis, m, Binv):
                    status = SINGULAR
                    break
                since = 0
                _duals(A, c, Binv, basis, state, d, m, N, y)
            _primal(A, b, x, Binv, basis, state, lb, ub, big, m, N, rsc)
            fresh = True
            it -= 1
            continue
        if q < 0:
            # every candidate flipped (or none): the row cannot be repaired
            for j in range(N):
                if state[j] == 3 or state[j] == 4:
                    status = UNCERTAIN
            if status == OPTIMAL:
                status = INFEASIBLE
            break
        fresh = False
        # ---- bound flips ----------------------------------------------------------
        if nf > 0:
            for i in range(m):
                w[i] = 0.0
            for k in range(nf):
                j = flips[k]
                old = x[j]
                state[j] = 2 if state[j] == 1 else 1
                new = lb[j] if state[j] == 1 else ub[j]
                x[j] = new
                dx = new - old
                for i in range(m):
                    w[i] += A[i, j] * dx
            for k in range(m):
                s = 0.0
                for i in range(m):
                    s += Binv[k, i] * w[i]
                x[basis[k]] -= s
        # ---- primal step, dual step, basis change ---------------------------------
        for k in range(m):
            s = 0.0
            for i in range(m):
                s += Binv[k, i] * A[i, q]
            col[k] = s
        tp = (x[p] - target) / col[r]
        for k in range(m):
            x[basis[k]] -= tp * col[k]
        x[q] += tp
        x[p] = target
        # a reduced cost of the wrong sign (within Harris' tolerance) counts as zero
        td = d[q] / alpha[q] if _dd(q, state, d) > 0.0 else 0.0
        from_artificial = state[q] >= 3
        for j in range(N):
            if state[j] != 0:
                d[j] -= td * alpha[j]
        d[p] = -td
        d[q] = 0.0
        basis[r] = q
        state[q] = 0
        state[p] = 1 if sigma > 0 else 2
        piv = 1.0 / col[r]
        for i in range(m):
            Binv[r, i] *= piv
        for k in range(m):
            if k != r:
                f = col[k]
                if f != 0.0:
                    for i in range(m):
                        Binv[k, i] -= f * Binv[r, i]
        since += 1
        if from_artificial:
            # a variable left its artificial bound: values from scratch, without ``big``
            _primal(A, b, x, Binv, basis, state, lb, ub, big, m, N, rsc)
        if since >= REFACTOR:
            since = 0
            if not _factor(A, basis, m, Binv):
                status = SINGULAR
                break
            _duals(A, c, Binv, basis, state, d, m, N, y)
            _primal(A, b, x, Binv, basis, state, lb, ub, big, m, N, rsc)
    if status == OPTIMAL:
        obj = 0.0
        for j in range(N):
            obj += c[j] * x[j]
        F[2] = obj
    elif status == INFEASIBLE:
        # the basis is still dual feasible: keep it for the next call, refactorised
        if not fresh:
            if _factor(A, basis, m, Binv):
                since = 0
                _duals(A, c, Binv, basis, state, d, m, N, y)
            else:
                iw[3] = 0
    else:
        iw[3] = 0  # the next call starts from the crash basis
    iw[4] = status
    iw[5] = it
    iw[7] = since
    return status


@njit(cache=True, nogil=True)
def chain(F0, I0, F1, I1, F2, I2, S, w, out):  # pragma: no cover - compiled
    """Exact LP; when infeasible, least L1 row error, then least cost at that error.

    Problem 0 is ``A0 x = rs * w``; problems 1 and 2 are its elastic forms with the
    same right-hand side in their first ``m0`` rows (problem 2's last row is the error
    bound, set here to ``e* (1 + rtol) + atol``). ``S`` holds ``rs`` (m0), ``cs`` (n),
    ``rtol``, ``atol``. The first ``n = len(out)`` values of the answer, times the
    column scales ``cs``, go to ``out``. Returns ``(phase, status, iterations, e*)``:
    the phase last solved (0 or, when problem 0 is infeasible, 1 when problem 1 was
    not solved to optimality, else 2) and its status; ``out`` holds an answer only when
    that status is optimal.
    """
    m0 = I0[0]
    N0 = I0[1]
    n = out.shape[0]
    rtol = S[m0 + n]
    atol = S[m0 + n + 1]
    o_b0 = HF + 3 * N0
    for i in range(m0):
        F0[o_b0 + i] = S[i] * w[i]
    st = simplex(F0, I0)
    iters = I0[5]
    if st != INFEASIBLE:
        if st == OPTIMAL:
            o_x = HF + 3 * N0 + m0
            for j in range(n):
                out[j] = F0[o_x + j] * S[m0 + j]
        return 0, st, iters, 0.0
    N1 = I1[1]
    m2 = I2[0]
    N2 = I2[1]
    o_b1 = HF + 3 * N1
    o_b2 = HF + 3 * N2
    for i in range(m0):
        F1[o_b1 + i] = F0[o_b0 + i]
        F2[o_b2 + i] = F0[o_b0 + i]
    st = simplex(F1, I1)
    iters += I1[5]
    if st != OPTIMAL:
        return 1, st, iters, np.nan
    e = F1[2]
    F2[o_b2 + m2 - 1] = e * (1.0 + rtol) + atol
    st = simplex(F2, I2)
    iters += I2[5]
    if st == OPTIMAL:
        o_x = HF + 3 * N2 + m2
        for j in range(n):
            out[j] = F2[o_x + j] * S[m0 + j]
    # problem 2 is feasible (problem 1's answer meets its bound): anything but an
    # optimum is left for the caller to settle
    return 2, st, iters, e


@njit(cache=True, nogil=True, inline="always")
def row_duals(F, iw, y):  # pragma: no cover - compiled
    """Dual values ``y = B^{-T} c_B`` of the rows at the basis left in ``F``/``iw``."""
    m = iw[0]
    N = iw[1]
    o_c = HF
    o_binv = HF + 4 * N + m
    for i in range(m):
        y[i] = 0.0
    for k in range(m):
        cb = F[o_c + iw[HI + k]]
        if cb != 0.0:
            for i in range(m):
                y[i] += cb * F[o_binv + k * m + i]


@njit(cache=True, nogil=True, inline="always")
def warm_optimal(F, iw, dfix):  # pragma: no cover - compiled
    """:func:`simplex` when the warm basis is optimal for the new ``b``: True if it was.

    The steps :func:`simplex` takes when no pivot is needed, in its order and with its
    arithmetic (``dfix``: its ``1e-12 * max(1, max |c|)``): the states from the
    reduced costs, the basic values, no bound violated, then the objective and the
    status; ``F``/``iw`` end as :func:`simplex` leaves them. False (nothing decided)
    without a valid warm basis, with a variable at an artificial bound or when a basic
    value violates a bound: then :func:`simplex` is called and repeats these steps
    (they are idempotent) before it pivots.
    """
    if iw[3] == 0 or iw[6] == 0:
        return False
    m = iw[0]
    N = iw[1]
    ptol = F[0]
    o_c = HF
    o_lb = o_c + N
    o_ub = o_lb + N
    o_b = o_ub + N
    o_x = o_b + m
    o_binv = o_x + N
    o_d = o_binv + m * m
    o_a = o_d + N
    o_r = o_a + m * N + N + 3 * m
    c = F[o_c:o_lb]
    lb = F[o_lb:o_ub]
    ub = F[o_ub:o_b]
    x = F[o_x:o_binv]
    d = F[o_d:o_a]
    basis = iw[HI : HI + m]
    state = iw[HI + m : HI + m + N]
    _assign(state, d, lb, ub, N, dfix)
    for j in range(N):
        if state[j] >= 3:
            return False
    _primal(
        F[o_a : o_a + m * N].reshape((m, N)),
        F[o_b:o_x],
        x,
        F[o_binv:o_d].reshape((m, m)),
        basis,
        state,
        lb,
        ub,
        1.0,  # the artificial bounds' distance: unused, no variable is at one
        m,
        N,
        F[o_r : o_r + m],
    )
    for k in range(m):
        j = basis[k]
        if x[j] < lb[j] - ptol or x[j] > ub[j] + ptol:
            return False
    obj = 0.0
    for j in range(N):
        obj += c[j] * x[j]
    F[2] = obj
    iw[4] = OPTIMAL
    iw[5] = 0
    return True


@njit(cache=True, nogil=True)
def _dfix(F, iw):  # pragma: no cover - compiled
    """:func:`simplex`'s ``dfix`` of the problem in ``F``/``iw`` (its costs do not change)."""
    cmax = 1.0
    for j in range(iw[1]):
        cmax = max(cmax, abs(F[HF + j]))
    return 1e-12 * cmax


@njit(cache=True, nogil=True, inline="always")
def meets(x, w, C):  # pragma: no cover - compiled
    """``lo <= x <= hi`` and ``max_i |(D x - w)_i| <= tol``, with ``C`` = lo | hi | D | tol.

    ``D`` is row-major (len(w), len(x)); a NaN in ``x`` fails the bound test.
    """
    n = x.shape[0]
    m = w.shape[0]
    for j in range(n):
        if not (C[j] <= x[j] and x[j] <= C[n + j]):
            return False
    tol = C[2 * n + m * n]
    o = 2 * n
    for i in range(m):
        r = -w[i]
        for j in range(n):
            r += C[o + i * n + j] * x[j]
        if abs(r) > tol:
            return False
    return True


@njit(cache=True, nogil=True, inline="always")
def separated(y, w, C, n):  # pragma: no cover - compiled
    """``y.w > h(y) = sum_j max(p_j lo_j, p_j hi_j)``, ``p = y D``, by ``cert * size``.

    ``C`` = lo | hi | D | tol | f_min | f_max | cert | ... (the bounds of ``h`` are
    f_min, f_max); ``size = |y|.|w| + sum_j |h_j|``. Returns ``(separates, margin)``,
    ``margin = y.w - h(y)``.
    """
    m = w.shape[0]
    o = 2 * n
    o_f = 2 * n + m * n + 1
    cert = C[o_f + 2 * n]
    margin = 0.0
    size = 0.0
    for i in range(m):
        margin += y[i] * w[i]
        size += abs(y[i]) * abs(w[i])
    for j in range(n):
        pj = 0.0
        for i in range(m):
            pj += y[i] * C[o + i * n + j]
        h = max(pj * C[o_f + j], pj * C[o_f + n + j])
        margin -= h
        size += abs(h)
    return margin > cert * size, margin


@njit(cache=True, nogil=True, inline="always")
def l1_certificate(x, y, w, C, n, margin, R):  # pragma: no cover - compiled
    """The saturated answer's certificate: ``R[3]`` bound, ``R[4]`` error; True when near.

    ``C`` = lo | hi | D | tol | f_min | f_max | cert | wv (m) | rtol | atol. Any
    direction ``y`` bounds the least weighted L1 error from below:
    ``sum_j wv_j |(D F - w)_j| >= (y.w - h(y)) / max_j (|y_j| / wv_j)``. The answer is
    near when its own error exceeds that bound by at most ``rtol * error + atol``.
    """
    m = w.shape[0]
    o = 2 * n
    o_w = 4 * n + m * n + 2
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(y[i]) / C[o_w + i])
    bound = margin / scale if scale > 0.0 else 0.0
    err = 0.0
    for i in range(m):
        r = -w[i]
        for j in range(n):
            r += C[o + i * n + j] * x[j]
        err += C[o_w + i] * abs(r)
    R[3] = bound
    R[4] = err
    return err - bound <= C[o_w + m] * err + C[o_w + m + 1]


@njit(cache=True, nogil=True)
def chain_checked(F0, I0, F1, I1, F2, I2, S, w, out, C, R):  # pragma: no cover - compiled
    """:func:`chain`, then the acceptance tests: returns ``(verdict, iterations)``.

    ``R`` gets ``phase, status, e*, bound, error``. ``verdict`` 1: a phase-0 answer
    passes :func:`meets` (then variables with ``f_min = f_max`` are put at that value
    exactly, as for verdict 2); 2: a phase-2 answer lies within ``lo, hi``, misses ``w``
    (not :func:`meets`), problem 1's row duals, scaled by the row scales, separate
    ``w`` from what ``f_min <= x <= f_max`` make (:func:`separated`) and the answer's
    weighted L1 error is within the tolerance of the bound they give
    (:func:`l1_certificate`); 3: as 2 but the error is not within it; 0: none of these.
    """
    ph, st, it, e = chain(F0, I0, F1, I1, F2, I2, S, w, out)
    R[0] = ph
    R[1] = st
    R[2] = e
    R[3] = np.nan
    R[4] = np.nan
    if st != OPTIMAL:
        return 0, it
    if ph == 0:
        if not meets(out, w, C):
            return 0, it
        _at_fixed(out, C, w.shape[0])
        return 1, it
    n = out.shape[0]
    for j in range(n):
        if not (C[j] <= out[j] and out[j] <= C[n + j]):
            return 0, it
    if meets(out, w, C):
        return 0, it
    m0 = I0[0]
    y = np.empty(m0)
    row_duals(F1, I1, y)
    for i in range(m0):
        y[i] *= S[i]
    ok, margin = separated(y, w, C, n)
    if not ok:
        return 0, it
    if not l1_certificate(out, y, w, C, n, margin, R):
        return 3, it
    _at_fixed(out, C, m0)
    return 2, it


@njit(cache=True, nogil=True)
def _at_fixed(out, C, m):  # pragma: no cover - compiled
    """Put each variable whose check bounds are equal (``f_min = f_max``) at that value.

    For an answer inside ``lo, hi``: those variables are then within round-off of it.
    """
    n = out.shape[0]
    o_f = 2 * n + m * n + 1
    for j in range(n):
        v = C[o_f + j]
        if v == C[o_f + n + j]:
            out[j] = v


@njit(cache=True, nogil=True)
def chain_packed(FB, IB, w, out):  # pragma: no cover - compiled
    """:func:`chain_checked` on problems packed in two arrays: one call, four arguments.

    ``IB[:3]`` start the three problems' ``iw`` in ``IB`` (``IB[3]`` ends the last);
    ``IB[4:11]`` start ``F0, F1, F2, S, C, R`` in ``FB`` and end ``R``. ``R[5]`` is 1
    after a call that needed no pivot: the next one first tries :func:`warm_optimal`
    on problem 0, as :func:`chain_packed_batch` does row after row (the answer, the
    verdict and the state left are those of :func:`chain_checked`).
    """
    f = IB[4:11]
    F0 = FB[f[0] : f[1]]
    I0 = IB[IB[0] : IB[1]]
    S = FB[f[3] : f[4]]
    C = FB[f[4] : f[5]]
    R = FB[f[5] : f[6]]
    if R[5] == 1.0:
        m0 = I0[0]
        o_b0 = HF + 3 * I0[1]
        for i in range(m0):
            F0[o_b0 + i] = S[i] * w[i]
        if warm_optimal(F0, I0, _dfix(F0, I0)):
            o_x0 = o_b0 + m0
            for j in range(out.shape[0]):
                out[j] = F0[o_x0 + j] * S[m0 + j]
            R[0] = 0.0
            R[1] = OPTIMAL
            R[2] = 0.0
            R[3] = np.nan
            R[4] = np.nan
            if not meets(out, w, C):
                return 0, 0
            _at_fixed(out, C, m0)
            return 1, 0
    v, it = chain_checked(
        F0,
        I0,
        FB[f[1] : f[2]],
        IB[IB[1] : IB[2]],
        FB[f[2] : f[3]],
        IB[IB[2] : IB[3]],
        S,
        w,
        out,
        C,
        R,
    )
    R[5] = 1.0 if R[0] == 0.0 and R[1] == OPTIMAL and it == 0 else 0.0
    return v, it


@njit(cache=True, nogil=True)
def chain_packed_batch(FB, IB, W, out, verdicts, iters, results):  # pragma: no cover - compiled
    """:func:`chain_packed` for each row of ``W`` in turn (each warm-started by the previous).

    Row ``k``: the answer in ``out[k]``, ``verdicts[k]`` and ``iters[k]`` as
    :func:`chain_packed` returns them and ``results[k]`` its ``R`` (phase, status,
    ``e*``, bound, error). A row after one that needed no pivot first tries
    :func:`warm_optimal` on problem 0; the answers, the verdicts and the state left are
    those of :func:`chain_packed` called row by row.
    """
    f = IB[4:11]
    F0 = FB[f[0] : f[1]]
    I0 = IB[IB[0] : IB[1]]
    F1 = FB[f[1] : f[2]]
    I1 = IB[IB[1] : IB[2]]
    F2 = FB[f[2] : f[3]]
    I2 = IB[IB[2] : IB[3]]
    S = FB[f[3] : f[4]]
    C = FB[f[4] : f[5]]
    R = FB[f[5] : f[6]]
    m0 = I0[0]
    n = out.shape[1]
    o_b0 = HF + 3 * I0[1]
    o_x0 = o_b0 + m0
    dfix0 = _dfix(F0, I0)
    still = False  # the previous row needed no pivot
    for k in range(W.shape[0]):
        w = W[k]
        x = out[k]
        if still:
            for i in range(m0):
                F0[o_b0 + i] = S[i] * w[i]
            if warm_optimal(F0, I0, dfix0):
                for j in range(n):
                    x[j] = F0[o_x0 + j] * S[m0 + j]
                R[0] = 0.0
                R[1] = OPTIMAL
                R[2] = 0.0
                R[3] = np.nan
                R[4] = np.nan
                if meets(x, w, C):
                    _at_fixed(x, C, m0)  # as chain_checked does
                    verdicts[k] = 1
                else:
                    verdicts[k] = 0
                iters[k] = 0
                for i in range(5):
                    results[k, i] = R[i]
                continue
        v, it = chain_checked(F0, I0, F1, I1, F2, I2, S, w, x, C, R)
        verdicts[k] = v
        iters[k] = it
        for i in range(5):
            results[k, i] = R[i]
        still = R[0] == 0.0 and R[1] == OPTIMAL and it == 0


@njit(cache=True, nogil=True)
def chain_bounds(FB, IB, f_min, f_max, lo, hi):  # pragma: no cover - compiled
    """New bounds of the packed problems of :func:`chain_packed` and of their check.

    The first ``n = len(f_min)`` variables of the three problems get the bounds
    ``f_min / cs`` and ``f_max / cs`` (``cs``: the column scales in ``S``); the check
    (``C``) gets ``lo, hi`` (its band) and ``f_min, f_max`` (the bounds of ``h``).
    """
    f = IB[4:11]
    n = f_min.shape[0]
    m0 = IB[IB[0]]
    o_cs = f[3] + m0
    for k in range(3):
        N = IB[IB[k] + 1]
        o_lb = f[k] + HF + N
        o_ub = o_lb + N
        for j in range(n):
            FB[o_lb + j] = f_min[j] / FB[o_cs + j]
            FB[o_ub + j] = f_max[j] / FB[o_cs + j]
    o_c = f[4]
    o_f = o_c + 2 * n + m0 * n + 1
    for j in range(n):
        FB[o_c + j] = lo[j]
        FB[o_c + n + j] = hi[j]
        FB[o_f + j] = f_min[j]
        FB[o_f + n + j] = f_max[j]

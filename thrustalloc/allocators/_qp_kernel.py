"""The ``qp`` hot path's compiled pieces (numba): cost, box QP, met test, certificate.

:func:`linear_cost` is ``q = G C + q0``; :func:`scaled_met` is
:meth:`~thrustalloc.allocators.verdict.Verdict.met` (the rule) on thrusts given in the
solver's scaled units, with the constants the verdict packs
(:meth:`~thrustalloc.allocators.verdict.Verdict.packed`); :func:`l2_certificate` is
the saturated answer's certificate of :func:`~thrustalloc.allocators.certificate.certify`
for the weighted L2 error, on the one direction it has for ``qp``. :func:`qp_call`
runs them around the ``boxqp`` backend's kernel, so the control-loop case of
``allocate()`` is one compiled call; :func:`qp_rows` is its loop for
``allocate_batch``. Imported when an allocator that uses them is built, never by
``import thrustalloc``.
"""

from __future__ import annotations

import numpy as np

from thrustalloc.solvers._boxqp_kernel import HF
from thrustalloc.solvers._boxqp_kernel import solve as box_solve
from thrustalloc.solvers.jitcache import njit

__all__ = ["l2_certificate", "linear_cost", "qp_call", "qp_rows", "scaled_met"]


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


@njit(cache=True, nogil=True)
def l2_certificate(x, w, C, E, R):  # pragma: no cover - compiled
    """The saturated answer's certificate, from its own residual direction.

    ``x`` (N) misses ``w``; ``C`` is :func:`scaled_met`'s, ``E`` = ``f_min`` (n) |
    ``f_max`` (n) | ``f_ref`` | ``slack`` | ``SATURATED_RTOL`` | ``CERT_RTOL``.
    ``y = W_v^2 (w - D x)`` (the direction ``certify`` and ``Verdict.out_of_reach``
    try first) must separate ``w`` from what the limits make
    (:meth:`Verdict.separates`); then ``R`` = bound (:func:`error_bound`), gap, error.
    Returns 0 when ``x`` is outside the band or ``y`` does not separate (the Python
    verdict decides), 2 when the gap is within ``certify``'s tolerance, 3 when not.
    """
    n = x.shape[0]
    m = w.shape[0]
    for j in range(n):
        if not (C[n + j] <= x[j] and x[j] <= C[2 * n + j]):
            return 0
    o = 3 * n
    o_w = o + m * n
    r = np.empty(m)
    top = 0.0
    for i in range(m):
        v = w[i]
        for j in range(n):
            v -= C[o + i * n + j] * x[j]
        r[i] = C[o_w + i] * v  # W_v (w - D x)
        top = max(top, abs(r[i]))
    if not (top > 0.0) or top == np.inf:
        return 0
    # y = W_v r / top: max |y_i| / wv_i = 1, as error_bound scales it
    err2 = 0.0
    margin = 0.0
    size = 0.0
    y = np.empty(m)
    for i in range(m):
        a = r[i] / top
        err2 += a * a
        y[i] = C[o_w + i] * a
        margin += y[i] * w[i]
        size += abs(y[i]) * abs(w[i])
    for j in range(n):
        p = 0.0
        for i in range(m):
            p += y[i] * C[o + i * n + j]
        h = max(p * E[j], p * E[n + j])
        margin -= h
        size += abs(h)
    f_ref, slack, rtol, cert = E[2 * n], E[2 * n + 1], E[2 * n + 2], E[2 * n + 3]
    if not (margin > cert * size) or margin == np.inf:
        return 0
    err = top * np.sqrt(err2)
    bound = margin / np.sqrt(max(err2, 1.0))
    gap = err - bound
    R[0] = bound
    R[1] = gap
    R[2] = err
    return 2 if gap <= rtol * (err + f_ref) + slack / err else 3


@njit(cache=True, nogil=True)
def qp_call(K, F, iw, w, OR):  # pragma: no cover - compiled
    """One ``qp`` allocate() in one call: cost, box QP, met test, certificate.

    ``K`` = ``G`` (n x m, row-major) | ``q0`` (n) | :func:`scaled_met`'s ``C`` |
    :func:`l2_certificate`'s ``E``; ``F``, ``iw``: the box-QP kernel's problem
    (:mod:`thrustalloc.solvers._boxqp_kernel`), solved warm. Returns -1 when the
    kernel proves no answer, 1 when :func:`scaled_met` passes on ``out``, else
    :func:`l2_certificate`'s code. ``OR`` = ``out`` (n, the thrusts) | ``R`` (bound,
    gap, error, iterations): one argument for both.
    """
    n = iw[0]
    out = OR[:n]
    R = OR[n:]
    m = w.shape[0]
    oq = HF + n * n
    for j in range(n):
        v = K[n * m + j]
        for i in range(m):
            v += K[j * m + i] * w[i]
        F[oq + j] = v
    st = box_solve(F, iw)
    R[3] = iw[4]
    if st != 0:
        return -1
    ox = oq + 3 * n
    oc = n * m + n
    oe = oc + 3 * n + m * n + m + 2
    C = K[oc:oe]
    if scaled_met(F[ox : ox + n], w, C, out):
        return 1
    return l2_certificate(out, w, C, K[oe:], R)


@njit(cache=True, nogil=True)
def qp_rows(K, F, iw, W, X, status, iters):  # pragma: no cover - compiled
    """:func:`qp_call`'s cost and box QP for each row of ``W``, in turn (warm).

    ``X[k]`` = the thrusts ``s * x`` (N) and ``status[k]`` the kernel's status of row
    ``k``; a row not proven starts the next one cold, as the per-call path does.
    """
    n = iw[0]
    m = W.shape[1]
    oq = HF + n * n
    ox = oq + 3 * n
    oc = n * m + n
    for k in range(W.shape[0]):
        for j in range(n):
            v = K[n * m + j]
            for i in range(m):
                v += K[j * m + i] * W[k, i]
            F[oq + j] = v
        st = box_solve(F, iw)
        status[k] = st
        iters[k] = iw[4]
        for j in range(n):
            X[k, j] = K[oc + j] * F[ox + j]
        if st != 0:
            iw[2] = 0

r"""The certificate of a ``saturated`` answer: a lower bound on the least error, and the gap.

A demand out of reach is answered by ``lp`` and ``qp`` with the thrusts whose wrench
is nearest to it: least weighted L1 error (``lp``) or least weighted L2 error
(``qp``), ``e(F) = \lVert W_v (D F - C) \rVert`` with ``W_v = diag(1/L, 1/L, 1/L, 1,
1, 1)``. Whatever backend produced them, the allocator proves how near they are on its
own. Any direction ``y`` in wrench space bounds the least error from below: with
``h(y) = max over the limits of y . D F``,

.. math::

    e(F) \ge \frac{y \cdot C - h(y)}{\lVert W_v^{-1} y \rVert_*}
    \quad\text{for every } f_{min} \le F \le f_{max}

(``*``: the dual norm, ``max`` for L1 and L2 for L2). The bound is the largest over
the candidate directions: the duals of ``lp``'s nearest-wrench LP when the backend
has them, the answer's own residual ``W_v^2 (C - D F)`` (exact for the L2 nearest
point) and an L1 dual rebuilt from the answer (signs of the residual, completed on the
rows it meets so that every thruster strictly inside its limits is orthogonal to it).
For the true nearest point the best of them equals the least error to round-off.

The answer is *certified* when its gap, ``e(F) - bound``, is at most
``SATURATED_RTOL * (e(F) + f_ref) + slack / e(F)``; ``slack`` is zero for ``lp`` and,
for ``qp``, what its regularisation may cost (:func:`qp_slack`): the regularised
minimiser trades a little error for a unique answer. An answer whose gap is larger
goes to the next backend of the chain, and the answer is ``failed`` (``f_min``) when
none is certified. The bound and the gap are the answer's ``error_bound`` and
``error_gap``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocators.verdict import Verdict

__all__ = [
    "SATURATED_RTOL",
    "Certificate",
    "certify",
    "certify_rows",
    "error_bound",
    "not_nearest",
    "qp_slack",
]

FloatArray = NDArray[np.float64]

#: Relative tolerance on the gap of a saturated answer (of its error plus ``f_ref``).
SATURATED_RTOL = 1e-8

#: Demands up to this size are certified in their own units (no overflow in the sums).
_SAFE = 1e250
_TINY = np.finfo(float).tiny

#: ``(bound, gap, certified)``: the lower bound on the least weighted error (N), the
#: answer's error above it (N) and whether that is within the tolerance.
Certificate = tuple[float, float, bool]


def error_bound(
    verdict: Verdict, y: FloatArray, wrench: FloatArray, wv: FloatArray, l2: bool
) -> Any:
    """The lower bound on the least weighted error that direction ``y`` proves (N).

    ``y`` and ``wrench`` are one direction and one demand, shape (6,) (a float is
    returned), or one per row, shape (k, 6) (an array of shape (k,)).

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> from thrustalloc.allocators.verdict import Verdict
    >>> cfg = ta.load_config("paper16")
    >>> v = Verdict(cfg, cfg.f_min, cfg.f_max)
    >>> far = np.array([0, 0, 0, 1.0, 0, 0])  # 1 N along x
    >>> reach_x = float(np.maximum(cfg.D[3] * cfg.f_max, 0).sum())
    >>> bool(abs(error_bound(v, np.eye(6)[3], far, np.ones(6), False) - (1 - reach_x)) < 1e-12)
    True
    >>> error_bound(v, np.eye(6)[[3, 0]], np.array([far, 0 * far]), np.ones(6), False).shape
    (2,)
    """
    z = np.abs(y) / wv
    # the bound does not depend on the scale of y; scaled to max |y_j| / wv_j = 1 it
    # stays finite (y = 0, divided by the tiny, stays 0 and proves the bound 0)
    top = np.maximum(z.max(axis=-1, keepdims=True), _TINY)
    y = y / top
    z = z / top
    p = y @ verdict.D
    h = np.maximum(p * verdict.f_min, p * verdict.f_max).sum(axis=-1)
    scale = np.sqrt(np.maximum(np.vecdot(z, z), 1.0)) if l2 else 1.0  # >= 1 unless y = 0
    bound = (np.vecdot(y, wrench) - h) / scale
    return float(bound) if bound.ndim == 0 else bound


def _l1_direction(verdict: Verdict, x: FloatArray, gap: FloatArray, wv: FloatArray) -> FloatArray:
    """An L1 dual rebuilt from the answer: ``wv sign(C - D F)``, completed on met rows.

    On rows the answer meets the dual may take any value in ``[-wv, wv]``; they are
    chosen (least squares, then clipped) so that thrusters strictly inside their
    limits contribute nothing to ``y . D F``, as at the optimum.
    """
    met = np.abs(gap) <= 1e-9 * (np.abs(gap).max() + verdict.scale)
    y = wv * np.sign(gap) * ~met
    if met.any():
        span = verdict.f_max - verdict.f_min
        inside = (x > verdict.f_min + 1e-9 * span) & (x < verdict.f_max - 1e-9 * span)
        if inside.any():
            A = verdict.D[np.ix_(met, inside)].T
            rhs = -(y @ verdict.D[:, inside])
            z = np.linalg.lstsq(A, rhs, rcond=None)[0]
            y[met] = np.clip(z, -wv[met], wv[met])
    return y


def certify(
    verdict: Verdict | Any,
    x: FloatArray,
    wrench: FloatArray,
    wv: FloatArray,
    l2: bool,
    f_ref: float,
    slack: float = 0.0,
    duals: Iterable[FloatArray] = (),
) -> Certificate:
    """The certificate of thrusts ``x`` (in limits) as the nearest answer to ``wrench``.

    Parameters
    ----------
    verdict : Verdict
        The allocator's (layout and limits in force).
    x : ndarray, shape (n,)
        The answer's thrusts, N.
    wrench : ndarray, shape (6,)
        The demand.
    wv : ndarray, shape (6,)
        Row weights of the error.
    l2 : bool
        Weighted L2 error (``qp``); else weighted L1 (``lp``).
    f_ref : float
        The allocator's reference thrust, N (the tolerance's absolute part).
    slack : float
        The gap times the error (N²) the answer may trade for a unique one
        (:func:`qp_slack`).
    duals : iterable of ndarray, shape (6,)
        More candidate directions (a solver's duals, in wrench units).

    Returns
    -------
    Certificate

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> from thrustalloc.allocators.verdict import Verdict
    >>> cfg = ta.load_config("paper16")
    >>> lp = ta.allocator("lp", cfg)
    >>> far = np.array([0, 0, 0, 1.0, 0, 0])
    >>> a = lp.allocate(far)
    >>> v = Verdict(cfg, cfg.f_min, cfg.f_max)
    >>> bound, gap, ok = certify(v, a.thrusts, far, np.ones(6), False, 1.0)
    >>> ok, bool(gap < 1e-9)
    (True, True)
    """
    size = float(np.abs(wrench).max())
    if size > _SAFE:  # in units 2^k smaller, limits too: every term scales exactly
        k = 2.0 ** -math.frexp(size / _SAFE)[1]
        v = SimpleNamespace(D=verdict.D, f_min=verdict.f_min * k, f_max=verdict.f_max * k)
        v.scale = verdict.scale * k
        bound, gap, near = certify(
            v, x * k, wrench * k, wv, l2, f_ref * k, slack * k * k, [y * k for y in duals]
        )
        return bound / k, gap / k, near
    with np.errstate(all="ignore"):
        residual = wrench - verdict.D @ x  # C - D F
        r = wv * residual
        top = float(np.abs(r).max())
        a = np.abs(r / top) if top > 0 else np.zeros(6)  # scaled: no overflow
        err = top * float(np.sqrt(a @ a) if l2 else a.sum())
        # a solver's duals in either sign; the answer's own directions point outwards
        candidates = [k * y for y in duals for k in (1, -1)]
        candidates.append(wv * r)
        if not l2:
            candidates.append(_l1_direction(verdict, x, residual, wv))
        bounds = [error_bound(verdict, y, wrench, wv, l2) for y in candidates]
        bound = max((b for b in bounds if np.isfinite(b)), default=0.0)
        gap = err - bound
    return bound, gap, bool(gap <= _tolerance(err, f_ref, slack))


def _tolerance(err: Any, f_ref: float, slack: float) -> Any:
    """The largest gap of a certified answer whose error is ``err`` (N; a float or rows)."""
    if np.ndim(err) == 0:  # one answer: plain floats
        return SATURATED_RTOL * (err + f_ref) + (slack / err if err > 0 else np.inf)
    extra = np.divide(slack, err, out=np.full(err.shape, np.inf), where=err > 0)
    return SATURATED_RTOL * (err + f_ref) + extra


def certify_rows(
    verdict: Verdict,
    X: FloatArray,
    W: FloatArray,
    wv: FloatArray,
    l2: bool,
    f_ref: float,
    slack: float = 0.0,
    duals: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`certify` for rows: ``(bound, gap, near)``, arrays of shape (k,).

    ``X`` (k, n) are saturated answers to the demands ``W`` (k, 6). ``duals`` (k, 6),
    optional, are the first backend's nearest-wrench duals (wrench units): a row they
    separate from the attainable set (:meth:`Verdict.separates`) is certified by the
    bound they prove, as the compiled ``lp`` chain certifies its answer; any other row
    by :func:`certify`, with its dual among the candidates. Without duals, an L2 row's
    one candidate is its own residual direction, as in :func:`certify`.

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> from thrustalloc.allocators.verdict import Verdict
    >>> cfg = ta.load_config("paper16")
    >>> far = np.array([[0, 0, 0, 1.0, 0, 0]])
    >>> x = ta.allocator("qp", cfg).allocate(far[0]).thrusts
    >>> bound, gap, near = certify_rows(Verdict(cfg, cfg.f_min, cfg.f_max), x[None], far,
    ...                                 np.ones(6), True, 1.0)
    >>> near.tolist(), bool(gap[0] < 1e-9)
    ([True], True)
    """
    k = W.shape[0]
    bound, gap, near = np.empty(k), np.empty(k), np.zeros(k, dtype=bool)
    fast = np.abs(W).max(axis=1, initial=0.0) <= _SAFE
    if duals is not None:  # the compiled chain's: rows its duals separate
        fast &= verdict.separates(duals, W)
    elif not l2:
        fast[:] = False
    if fast.any():
        with np.errstate(all="ignore"):
            R = wv * (W[fast] - X[fast] @ verdict.D.T)
            err = np.sqrt((R * R).sum(axis=1)) if l2 else np.abs(R).sum(axis=1)
            # certify's one L2 candidate without duals: the answer's own direction
            Y = wv * R if duals is None else duals[fast]
            bound[fast] = error_bound(verdict, Y, W[fast], wv, l2)
            gap[fast] = err - bound[fast]
            near[fast] = gap[fast] <= _tolerance(err, f_ref, slack)
    alone = ~fast
    for i in np.flatnonzero(alone):
        more = () if duals is None else (duals[i],)
        bound[i], gap[i], near[i] = certify(verdict, X[i], W[i], wv, l2, f_ref, slack, more)
    return bound, gap, near


def qp_slack(
    eps: float, wu2: FloatArray, lb: FloatArray, ub: FloatArray, u_pref: FloatArray
) -> float:
    """The gap times the error that ``qp``'s regularisation may cost, in scaled units.

    At the minimiser of ``|M u - b|^2 + eps sum wu2 (u - u_pref)^2`` the residual
    direction bounds the least error to within ``gap * error <= eps sum wu2
    |u - u_pref| (ub - lb)`` (each thruster's multiplier is at most its regularisation
    gradient, over at most its range); this is that sum's largest value over
    ``lb <= u <= ub``. Multiply by ``f_ref**2`` for N².

    Examples
    --------
    >>> import numpy as np
    >>> qp_slack(1e-6, np.ones(2), np.zeros(2), np.ones(2), np.zeros(2))
    2e-06
    """
    far = np.maximum(np.abs(lb - u_pref), np.abs(ub - u_pref))
    return float(eps * (wu2 @ (far * (ub - lb))))


def not_nearest(error: float, bound: float) -> str:
    """Why an answer is refused as the nearest: its error, its gap and the bound.

    Examples
    --------
    >>> not_nearest(1.5, 1.0)[-60:]
    'weighted error 1.5 N, 0.5 N above the bound 1 N on the least'
    """
    return (
        f"not the nearest attainable wrench: weighted error {error:.6g} N, "
        f"{error - bound:.3g} N above the bound {bound:.6g} N on the least"
    )

"""The batch driver: statuses of many rows at once, and the rows that need the per-call path.

An allocator's ``_allocate_batch`` computes every row's thrusts its own way (a compiled
kernel, vectorised numpy, one solver call per row) and hands them here with what it
owns: its ``Verdict``, the size beyond which a
demand is *huge* and ``answer_rows(W, rows, out)``, its per-call path (the path of
``allocate()``, under its lock) for the rows these functions do not settle. Nothing
here reads an allocator's state: what it needs is passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Allocation
from thrustalloc.allocators.batch import FAILED, OPTIMAL, OUT_OF_LIMITS, SATURATED, BatchRows
from thrustalloc.allocators.verdict import Check, ReachResult, Verdict
from thrustalloc.config import ThrusterConfig

__all__ = [
    "call_rows",
    "checked_rows",
    "closed_form_rows",
    "huge_rows",
    "huge_scaled",
    "loop_rows",
    "scaled_rows",
    "solved_rows",
]

FloatArray = NDArray[np.float64]

#: ``answer_rows(W, rows, out)``: the allocator answers ``rows`` of ``W`` one by one
#: through its per-call path and writes them into ``out``.
AnswerRows = Callable[[FloatArray, np.ndarray, BatchRows], None]

#: ``certify(rows)``: ``(error_bound, error_gap, near)`` of the saturated answers of
#: ``rows`` (arrays, one entry per row), as ``allocate()`` certifies them.
CertifyRows = Callable[[np.ndarray], tuple[FloatArray, FloatArray, NDArray[np.bool_]]]


class Allocates(Protocol):
    """What :func:`call_rows` uses of an allocator: its public per-call face."""

    @property
    def config(self) -> ThrusterConfig: ...

    @property
    def backend(self) -> str: ...

    def allocate(self, wrench: FloatArray) -> Allocation: ...


def huge_rows(W: FloatArray, huge: float) -> NDArray[np.bool_]:
    """Rows whose largest component exceeds ``huge``: solved for their direction.

    Examples
    --------
    >>> import numpy as np
    >>> huge_rows(np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, -30.0]]), 10.0).tolist()
    [False, True]
    """
    if W.size == 0 or max(W.max(), -W.min()) <= huge:  # two whole-array reductions: fast
        return np.zeros(W.shape[0], dtype=bool)
    return np.abs(W).max(axis=1, initial=0.0) > huge


def huge_scaled(W: FloatArray, size: float | FloatArray, huge: float) -> FloatArray:
    """A huge demand scaled down to its direction at size ``huge``; any other as it is.

    The one place of the rule: a demand whose largest component ``size`` exceeds
    ``huge`` is solved for ``W * (huge / size)``, so no solver ever sees a huge number.

    Parameters
    ----------
    W : ndarray, shape (6,) or (k, 6)
        One demand, or rows of demands.
    size : float or ndarray, shape (k,)
        The largest component (absolute value) of the demand, or of each row.
    huge : float
        Size beyond which a demand is huge.

    Examples
    --------
    >>> import numpy as np
    >>> huge_scaled(np.array([0, 0, 0, 0, 40.0, -20.0]), 40.0, 10.0).tolist()
    [0.0, 0.0, 0.0, 0.0, 10.0, -5.0]
    """
    if W.ndim == 1:
        return W * (huge / size) if size > huge else W
    huge_ = size > huge
    if not huge_.any():
        return W
    T = W.copy()
    T[huge_] *= (huge / size[huge_])[:, None]
    return T


def scaled_rows(W: FloatArray, huge: float, size: FloatArray | None = None) -> FloatArray:
    """The rows as ``allocate()`` hands them to the solvers: a huge demand scaled down.

    A demand whose largest component exceeds ``huge`` is solved for its direction at
    that size (see :mod:`thrustalloc.allocators._solved`); such rows are then answered
    in full by the per-call path, this only keeps the solvers' warm starts in step
    with a loop of ``allocate()``.

    Examples
    --------
    >>> import numpy as np
    >>> scaled_rows(np.array([[0, 0, 0, 0, 40.0, -20.0]]), 10.0).tolist()
    [[0.0, 0.0, 0.0, 0.0, 10.0, -5.0]]
    """
    if size is None:  # the largest component of each row, when not known already
        size = np.abs(W).max(axis=1, initial=0.0)
    return huge_scaled(W, size, huge)


def loop_rows(n: int, W: FloatArray, answer_rows: AnswerRows) -> BatchRows:
    """The generic batch: every row of ``W`` through the per-call path.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc import Status
    >>> def answer_rows(W, rows, out):
    ...     for i in rows:
    ...         out.set_row(int(i), [0.0], Status.OPTIMAL, -1, "", "", "")
    >>> loop_rows(1, np.zeros((2, 6)), answer_rows).codes.tolist()
    [0, 0]
    """
    out = BatchRows.empty(W.shape[0], n)
    answer_rows(W, np.arange(W.shape[0]), out)
    return out


def call_rows(alloc: Allocates, W: FloatArray) -> BatchRows:
    """The rows through ``alloc.allocate`` itself, one call each.

    For the per-call state a batch kernel does not carry: a rate limit (each row's
    window comes from the previous row's command) and thrusters held fixed (their
    thrust set exactly).

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> rows = call_rows(ta.allocator("lp", ta.load_config("paper16")), np.zeros((2, 6)))
    >>> rows.codes.tolist(), float(rows.thrusts.sum())
    ([0, 0], 0.0)
    """
    out = BatchRows.empty(W.shape[0], alloc.config.n)
    default = alloc.backend
    for i in range(W.shape[0]):
        a = alloc.allocate(W[i])
        cert = (a.error_bound, a.error_gap)
        out.set_row(i, a.thrusts, a.status, a.iterations, a.message, a.backend, default, cert)
    return out


def closed_form_rows(
    verdict: Verdict, W: FloatArray, thrusts: FloatArray, huge: float, answer_rows: AnswerRows
) -> BatchRows:
    """Statuses of closed-form thrusts (``pinv``, ``nullspace``) by the vectorised verdict.

    Met rows are ``optimal``, finite rows outside the limits ``out_of_limits``; any
    other row (not finite, wrench missed, huge demand) goes through ``answer_rows``.

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> cfg = ta.load_config("paper16")
    >>> W = np.array([[0, 0, 0, 0.01, 0.01, 0.02]])
    >>> T = W @ np.linalg.pinv(cfg.D).T  # the pseudo-inverse: some thrusts negative
    >>> verdict = Verdict(cfg, cfg.f_min, cfg.f_max)
    >>> closed_form_rows(verdict, W, T, 1e3, lambda W, rows, out: None).codes.tolist()
    [2]
    """
    k = W.shape[0]
    thrusts = np.ascontiguousarray(thrusts)
    met, inside, _ = verdict.met_rows(thrusts, W)
    codes = np.where(met, OPTIMAL, OUT_OF_LIMITS).astype(np.int8)
    out = BatchRows(thrusts, codes, np.full(k, -1, dtype=np.int64))
    slow = ~met & inside  # wrench missed
    with np.errstate(all="ignore"):  # huge demands' thrusts may overflow the sum
        total = thrusts.sum()
    if not np.isfinite(total):  # some row not finite (or the sum overflows)
        slow |= ~inside & ~np.isfinite(thrusts).all(axis=1)  # not finite: the per-call path
    slow |= huge_rows(W, huge)
    answer_rows(W, np.flatnonzero(slow), out)
    return out


def checked_rows(
    W: FloatArray,
    first: tuple[FloatArray, np.ndarray, np.ndarray, FloatArray] | list[np.ndarray],
    big: NDArray[np.bool_],
    note: Callable[[float], str],
    answer_rows: AnswerRows,
) -> BatchRows:
    """Statuses of answers a compiled chain checked itself, read as ``allocate()`` reads them.

    ``first`` is ``(thrusts, verdicts, iterations, results)`` of the chain's call for
    each row (``ElasticChain.call_many``; ``results`` (k, 5): phase, status, ``e*``,
    bound, error). Verdict 1 is ``optimal``; verdict 2 ``saturated``, with the
    certificate ``(bound, error - bound)`` and the message ``note(e*)`` tells; any
    other row, and every huge demand (``big``), goes through ``answer_rows``.

    Examples
    --------
    >>> import numpy as np
    >>> first = (np.zeros((2, 1)), np.array([1, 2]), np.array([0, 3]),
    ...          np.array([[0, 0, 0, np.nan, np.nan], [2, 0, 1.5, 1.0, 1.5]]))
    >>> rows = checked_rows(np.zeros((2, 6)), first, np.zeros(2, bool), str, None)
    >>> rows.codes.tolist(), rows.error_gap.tolist()[1], rows.lazy(1)
    ([0, 1], 0.5, 'demand outside the attainable set: 1.5')
    """
    thrusts, verdicts, iters, results = first
    codes = np.full(W.shape[0], FAILED, dtype=np.int8)
    codes[verdicts == 1] = OPTIMAL
    sat = verdicts == 2
    codes[sat] = SATURATED
    out = BatchRows(thrusts, codes, iters)
    out.error_bound[sat] = results[sat, 3]
    out.error_gap[sat] = results[sat, 4] - results[sat, 3]
    slow = (codes == FAILED) | big
    sat &= ~slow
    e_star = results[:, 2]

    def lazy(i: int) -> str:
        return f"demand outside the attainable set: {note(float(e_star[i]))}" if sat[i] else ""

    out.lazy = lazy
    rows = np.flatnonzero(slow)
    if len(rows):
        answer_rows(W, rows, out)
    return out


def solved_rows(
    verdict: Verdict,
    W: FloatArray,
    first: tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray],
    reach: Callable[[FloatArray], ReachResult] | None,
    huge: float,
    answer_rows: AnswerRows,
    note: Callable[[int], str] | None = None,
    directions: FloatArray | None = None,
    checked: tuple[NDArray[np.bool_], NDArray[np.bool_], FloatArray] | None = None,
    big: NDArray[np.bool_] | None = None,
    certify: CertifyRows | None = None,
) -> BatchRows:
    """Statuses of a solver allocator's first-backend answers, by the vectorised verdict.

    Parameters
    ----------
    verdict : Verdict
        The allocator's.
    W : ndarray, shape (k, 6)
        The demands.
    first : tuple
        ``(thrusts, claims_met, settled, iterations)`` for every row, from the first
        backend of the chain run over the rows. Rows it did not settle, huge demands
        and any answer the verdict does not accept at once go through ``answer_rows``
        (the rest of the chain, the feasibility check).
    reach : callable or None
        The first backend's independent feasibility check (``Verdict.judge``'s).
    huge : float
        Size beyond which a demand is huge.
    answer_rows : callable
        The allocator's per-call path over rows.
    note : callable, optional
        ``note(i)``: the allocator's note on a saturated row (else the verdict's).
    directions : ndarray, shape (k, 6), optional
        More candidate separating directions per row.
    checked : tuple, optional
        ``verdict.met_rows(thrusts, W)`` when the caller has it already (rows that are
        huge demands may be judged against their scaled form: they are answered again).
    big : ndarray of bool, shape (k,), optional
        ``huge_rows(W, huge)`` when the caller has it already.
    certify : callable, optional
        ``certify(rows)``: the certificate ``(bound, gap, near)`` (arrays) of the
        saturated answers of ``rows``, as ``allocate()`` gives it; a row not near goes
        through ``answer_rows`` (the next backend, or ``failed``).

    Returns
    -------
    BatchRows

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> cfg = ta.load_config("paper16")
    >>> verdict = Verdict(cfg, cfg.f_min, cfg.f_max)
    >>> first = (np.zeros((1, 16)), np.ones(1, bool), np.ones(1, bool), np.zeros(1, int))
    >>> rows = solved_rows(verdict, np.zeros((1, 6)), first, None, 1e3, lambda *a: None)
    >>> rows.codes.tolist()
    [0]
    """
    k = W.shape[0]
    n = verdict.n
    thrusts, claims, settled, iters = first
    met, inside, R = verdict.met_rows(thrusts, W) if checked is None else checked
    codes = np.full(k, FAILED, dtype=np.int8)
    codes[met & settled] = OPTIMAL
    maybe = settled & ~met & ~claims & inside
    sat = np.zeros(k, dtype=bool)
    if maybe.any():
        rows = np.flatnonzero(maybe)
        extra = None if directions is None else directions[rows]
        sat[rows] = verdict.out_of_reach_rows(W[rows], R[:, rows], extra)
    out = BatchRows(thrusts if thrusts.shape == (k, n) else np.empty((k, n)), codes, iters)
    # rows no cheap certificate settles: the allocator's own verdict, with its
    # independent feasibility check, on the same answer (as allocate() does)
    for i in np.flatnonzero(maybe & ~sat):
        check, detail = verdict.judge(thrusts[i], W[i], reach)
        if check is Check.MET:
            codes[i] = OPTIMAL
        elif check is Check.OUT_OF_REACH:
            sat[i] = True
            what = note(i) if note is not None else ""
            out.messages[int(i)] = f"demand outside the attainable set: {what or detail}"
    codes[sat] = SATURATED
    if sat.any():
        out.lazy = _saturated_note(verdict, R, sat, note)
    slow = ~(codes == OPTIMAL) & ~sat
    slow |= huge_rows(W, huge) if big is None else big
    rows = np.flatnonzero(sat & ~slow)
    if certify is not None and len(rows):
        out.error_bound[rows], out.error_gap[rows], near = certify(rows)
        slow[rows[~near]] = True
    sat &= ~slow  # answered again: their own message
    for i in np.flatnonzero(slow):
        out.messages.pop(int(i), None)
    answer_rows(W, np.flatnonzero(slow), out)
    return out


def _saturated_note(
    verdict: Verdict, R: FloatArray, sat: NDArray[np.bool_], note: Callable[[int], str] | None
) -> Callable[[int], str]:
    """The message of a saturated row, computed when it is read."""
    l2 = verdict.l2
    wv = verdict.wv

    def lazy(i: int) -> str:
        if not sat[i]:
            return ""
        what = note(i) if note is not None else ""
        if not what:
            err = R[:, i]
            err = float(np.linalg.norm(wv * err)) if l2 else float(np.abs(err).max())
            what = f"weighted wrench error {err:.6g} N" if l2 else f"wrench error {err:.6g}"
        return f"demand outside the attainable set: {what}"

    return lazy

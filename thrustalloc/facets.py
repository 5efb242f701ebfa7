r"""The facet table of a layout, streamed in chunks: one SVD per 5-column set, once.

Every hyperplane through 0 spanned by 5 linearly independent columns of ``D`` is a
facet direction of the attainable zonotope and a candidate separating hyperplane in the
positive-span test. Both the inscribed wrench ball and the positive span of every
subset that keeps those 5 columns follow from one table of those hyperplanes:

* the ball after thruster ``t`` fails uses the same facets minus those through ``t``,
  with ``t``'s term dropped from the support sums;
* the layout after a failure set ``F`` (one or two thrusters) keeps positive span iff
  it has rank 6 and no facet clear of ``F`` has all the other thrusters on one closed
  side, i.e. iff no such facet has its positive (or negative) side inside ``F``;
* moving the centre of mass maps ``D`` by an invertible ``M`` (``T' = T - \delta \times
  F``), so the moved facet normals are ``M^{-T} u``: no new SVD.

The 5-column sets are visited in colexicographic order (the order of their bit masks,
as in :func:`~thrustalloc.spanning.hyperplane_table`) in chunks of
:data:`FACET_CHUNK`, so memory is one chunk's ``(m, n)`` arrays for any layout size,
and the chunks can run on Dask (:mod:`thrustalloc.parallel`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import RANK_RTOL, column_norms_sq, subset_rank
from thrustalloc.spanning import SIDE_RTOL
from thrustalloc.subsets import SubsetChunk, iter_subset_chunks

__all__ = [
    "FACET_CHUNK",
    "BallSummary",
    "FacetChunk",
    "FacetSweep",
    "facet_chunk",
    "facet_sweep",
    "failure_spans",
    "shift_matrix",
    "survivors",
]

#: 5-column sets per chunk (a chunk of a 64-thruster layout holds ~10 (m, n) arrays).
FACET_CHUNK = 20_000

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class FacetChunk:
    """One chunk of the facet table (rows in colex order of the 5-column sets).

    Attributes
    ----------
    cols : ndarray of int, shape (m, 5)
        The 5 columns of each row.
    normals : ndarray, shape (m, 6)
        Unit normal of the hyperplane they span (meaningless where not ``spanning``).
    sv5 : ndarray, shape (m,)
        Fifth singular value of the 5 columns (rank 5 iff above the rank tolerance).
    side : ndarray, shape (m, n)
        ``normal . h_j`` for every thruster ``j``.
    """

    cols: NDArray[np.intp]
    normals: FloatArray
    sv5: FloatArray
    side: FloatArray


def facet_chunk(config: ThrusterConfig, chunk: SubsetChunk) -> FacetChunk:
    """Build one chunk of the facet table (one batched SVD)."""
    cols = chunk.indices()
    D = config.D
    if len(cols) == 0:
        return FacetChunk(cols, np.zeros((0, 6)), np.zeros(0), np.zeros((0, config.n)))
    u, sv, _ = np.linalg.svd(np.moveaxis(D[:, cols], 1, 0), full_matrices=True)
    normals = u[:, :, 5]
    return FacetChunk(cols, normals, sv[:, 4], normals @ D)


def shift_matrix(delta: NDArray[np.float64]) -> FloatArray:
    r"""``M`` with ``D' = M D`` when the centre of mass moves by ``delta``.

    About the moved centre the torque is :math:`T' = T - \delta \times F`.
    """
    dx, dy, dz = (float(x) for x in delta)
    cross = np.array([[0.0, -dz, dy], [dz, 0.0, -dx], [-dy, dx, 0.0]])
    M = np.eye(6)
    M[:3, 3:] = -cross
    return M


@dataclass
class BallSummary:
    """Running minimum of facet depths for one inscribed-ball question (see ``inscribed_ball``)."""

    depth: float = np.inf
    normal: FloatArray | None = None
    widest: float = 0.0
    half: float = np.inf
    facets: int = 0

    def merge(self, other: BallSummary) -> None:
        """Fold a later chunk's summary in (ties keep the earlier facet)."""
        if other.depth < self.depth:
            self.depth, self.normal = other.depth, other.normal
        self.widest = max(self.widest, other.widest)
        self.half = min(self.half, other.half)
        self.facets += other.facets


@dataclass
class FacetSweep:
    """Everything one pass over the facet table gives (see :func:`facet_sweep`).

    Attributes
    ----------
    ball : BallSummary
        The full layout's facets (the inscribed ball about zero and about the centre).
    shifted : list of BallSummary
        The same for each centre-of-mass shift asked for.
    failed_depth, failed_widest : ndarray, shape (n,)
        For each thruster ``t``: the smallest depth and widest slab over the facets not
        through ``t``, with ``t``'s term removed from the support sums (``inf`` / 0 when
        there is none).
    one_sided : bool
        Some facet has every thruster on one closed side (the layout does not
        positively span; only computed with ``spans=True``).
    blocked1 : ndarray of bool, shape (n,)
        Losing thruster ``t`` leaves a facet with every remaining thruster on one side.
    blocked2 : ndarray of bool, shape (n, n)
        The same for losing the pair ``(a, b)`` (symmetric).
    """

    n: int
    ball: BallSummary = field(default_factory=BallSummary)
    shifted: list[BallSummary] = field(default_factory=list)
    failed_depth: FloatArray | None = None
    failed_widest: FloatArray | None = None
    one_sided: bool = False
    blocked1: NDArray[np.bool_] | None = None
    blocked2: NDArray[np.bool_] | None = None

    def merge(self, other: FacetSweep) -> None:
        """Fold a later chunk's results in."""
        self.ball.merge(other.ball)
        if not self.shifted:
            self.shifted = [BallSummary() for _ in other.shifted]
        for a, b in zip(self.shifted, other.shifted, strict=True):
            a.merge(b)
        if other.failed_depth is not None:
            if self.failed_depth is None:
                self.failed_depth = np.full(self.n, np.inf)
                self.failed_widest = np.zeros(self.n)
            self.failed_depth = np.minimum(self.failed_depth, other.failed_depth)
            self.failed_widest = np.maximum(self.failed_widest, other.failed_widest)
        self.one_sided |= other.one_sided
        if other.blocked1 is not None:
            if self.blocked1 is None:
                self.blocked1 = np.zeros(self.n, dtype=bool)
                self.blocked2 = np.zeros((self.n, self.n), dtype=bool)
            self.blocked1 |= other.blocked1
            self.blocked2 |= other.blocked2


@dataclass(frozen=True, eq=False)
class _Question:
    """What a facet sweep computes (the context sent once to each worker)."""

    config: ThrusterConfig
    length: float
    failures: bool
    spans: bool
    shifts: tuple[FloatArray, ...]
    rank_tol: float
    failed_rank_tol: FloatArray
    side_tol: float


def _depths(
    normals: FloatArray, D: FloatArray, config: ThrusterConfig, length: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Scaled unit normals, per-thruster up and down support terms of each facet."""
    scale = np.array([length] * 3 + [1.0] * 3)
    w = normals * scale  # a normal u of span(h) becomes W^-1 u for span(W h)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    proj = (w / scale) @ D  # n^T [T/L; F] = (W n)^T C
    lo, hi = proj * config.f_min, proj * config.f_max
    return w, np.maximum(lo, hi), np.maximum(-lo, -hi), proj


def _ball(w: FloatArray, cu: FloatArray, cd: FloatArray) -> BallSummary:
    if len(w) == 0:
        return BallSummary()
    up, down = cu.sum(axis=1), cd.sum(axis=1)
    depth = np.minimum(up, down)
    i = int(np.argmin(depth))
    normal = w[i] if up[i] <= down[i] else -w[i]
    return BallSummary(
        depth=float(depth[i]),
        normal=normal.copy(),
        widest=float(np.max(up + down)),
        half=float(np.min(0.5 * (up + down))),
        facets=len(w),
    )


def _sweep_chunk(q: _Question, chunk: SubsetChunk) -> FacetSweep:
    """Everything :func:`facet_sweep` asks of one chunk of 5-column sets."""
    config, n = q.config, q.config.n
    fc = facet_chunk(config, chunk)
    out = FacetSweep(n)
    spanning = fc.sv5 > q.rank_tol
    normals, cols = fc.normals[spanning], fc.cols[spanning]
    w, cu, cd, _ = _depths(fc.normals, config.D, config, q.length)
    out.ball = _ball(w[spanning], cu[spanning], cd[spanning])
    for delta in q.shifts:
        M = shift_matrix(delta)
        moved = normals @ np.linalg.inv(M)  # rows of (M^-T u)^T
        moved /= np.linalg.norm(moved, axis=1, keepdims=True)
        mw, mcu, mcd, _ = _depths(moved, M @ config.D, config, q.length)
        out.shifted.append(_ball(mw, mcu, mcd))
    if q.failures:
        valid = fc.sv5[:, None] > q.failed_rank_tol[None, :]  # (m, n) per failed layout
        through = np.zeros((len(fc.cols), n), dtype=bool)
        through[np.arange(len(fc.cols))[:, None], fc.cols] = True
        valid &= ~through
        up, down = cu.sum(axis=1, keepdims=True), cd.sum(axis=1, keepdims=True)
        up_t, down_t = up - cu, down - cd
        depth_t = np.where(valid, np.minimum(up_t, down_t), np.inf)
        out.failed_depth = depth_t.min(axis=0) if len(depth_t) else np.full(n, np.inf)
        widest_t = np.where(valid, up_t + down_t, 0.0)
        out.failed_widest = widest_t.max(axis=0) if len(widest_t) else np.zeros(n)
    if q.spans:
        _spans(out, fc.side[spanning], cols, n, q.side_tol)
    return out


def _spans(out: FacetSweep, side: FloatArray, cols: NDArray[np.intp], n: int, tol: float) -> None:
    """Which failure sets of 0, 1 or 2 thrusters leave a facet with all others on one side.

    ``tol`` is the side tolerance of :func:`~thrustalloc.spanning.hyperplane_table`.
    """
    out.blocked1 = np.zeros(n, dtype=bool)
    out.blocked2 = np.zeros((n, n), dtype=bool)
    on = np.zeros((len(cols), n), dtype=bool)
    on[np.arange(len(cols))[:, None], cols] = True
    off = ~on  # thrusters that may fail without removing the facet
    for strict in (side > tol, side < -tol):
        count = strict.sum(axis=1)
        zero = count == 0
        if zero.any():  # the whole layout is one-sided: every failure set clear of it is too
            out.one_sided = True
            z = off[zero]
            out.blocked1 |= z.any(axis=0)
            zi = z.astype(np.int32)
            out.blocked2 |= (zi.T @ zi) > 0
        one = count == 1
        if one.any():  # blocked by losing that thruster, alone or with any other clear one
            a = np.argmax(strict[one], axis=1)
            out.blocked1[a] = True
            onehot = np.zeros((len(a), n), dtype=np.int32)
            onehot[np.arange(len(a)), a] = 1
            pairs = (onehot.T @ off[one].astype(np.int32)) > 0
            out.blocked2 |= pairs | pairs.T
        two = count == 2
        if two.any():  # blocked by losing exactly that pair
            ab = np.nonzero(strict[two])[1].reshape(-1, 2)
            out.blocked2[ab[:, 0], ab[:, 1]] = True
            out.blocked2[ab[:, 1], ab[:, 0]] = True
    np.fill_diagonal(out.blocked2, False)


def facet_sweep(
    config: ThrusterConfig,
    *,
    length: float,
    failures: bool = False,
    spans: bool = False,
    shifts: tuple[FloatArray, ...] | list[FloatArray] = (),
    chunk: int = FACET_CHUNK,
    scheduler: Any = None,
    progress: bool | None = None,
) -> FacetSweep:
    """One pass over every 5-column set of ``D``: balls, failure balls, failure spans.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (at least 5 thrusters).
    length : float
        ``L`` of the scaled wrench norm ``[T/L, F]``, m.
    failures : bool
        Also the ball after each single failure (same ``L``).
    spans : bool
        Also which single and double failures leave a one-sided facet (layouts of at most
        64 thrusters).
    shifts : sequence of ndarray (3,)
        Centre-of-mass displacements, m: the ball of each moved layout.
    chunk : int
        5-column sets per chunk.
    scheduler, progress
        Where the chunks run and whether to show progress (:mod:`thrustalloc.parallel`).
    """
    from thrustalloc.parallel import ChunkRunner, parse_positive_int, resolve_scheduler

    chunk = parse_positive_int(chunk, "chunk size")
    scheduler = resolve_scheduler(scheduler)
    n = config.n
    D = config.D
    failed_tol = np.array(
        [RANK_RTOL * np.linalg.norm(np.delete(D, t, axis=1), 2) for t in range(n)]
        if failures
        else np.zeros(n)
    )
    q = _Question(
        config=config,
        length=float(length),
        failures=failures,
        spans=spans,
        shifts=tuple(np.asarray(s, dtype=float) for s in shifts),
        rank_tol=RANK_RTOL * float(np.linalg.norm(D, 2)),
        failed_rank_tol=failed_tol,
        side_tol=SIDE_RTOL * float(np.sqrt(column_norms_sq(config).max())),
    )
    result = FacetSweep(n, shifted=[BallSummary() for _ in q.shifts])
    if failures:
        result.failed_depth = np.full(n, np.inf)
        result.failed_widest = np.zeros(n)
    if spans:
        result.blocked1 = np.zeros(n, dtype=bool)
        result.blocked2 = np.zeros((n, n), dtype=bool)
    if n < 5:
        return result
    chunks = iter_subset_chunks(n, 5, chunk, order="colex")
    with ChunkRunner(scheduler) as runner:
        for part in runner.imap(
            _sweep_chunk,
            chunks,
            context=q,
            total=comb(n, 5),
            weight=len,
            progress=progress,
            desc=f"facets of {n} thrusters",
            unit="facet",
        ):
            result.merge(part)
    return result


def survivors(n: int, failed: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Every set of ``failed`` lost thrusters (lex order) and the thrusters left by each."""
    from itertools import combinations

    lost = np.array(list(combinations(range(n), failed)), dtype=np.intp).reshape(-1, failed)
    keep = np.ones((len(lost), n), dtype=bool)
    keep[np.arange(len(lost))[:, None], lost] = False
    return lost, np.nonzero(keep)[1].reshape(len(lost), n - failed)


def failure_spans(
    config: ThrusterConfig, sweep: FacetSweep
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Positive span after each single and each double failure, from one facet sweep.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sweep : FacetSweep
        From :func:`facet_sweep` with ``spans=True``.

    Returns
    -------
    single : ndarray of bool, shape (n,)
        The layout without thruster ``t`` positively spans R^6.
    double : ndarray of bool, shape (n, n)
        The layout without thrusters ``a`` and ``b`` does (symmetric, False on the diagonal).
    """
    n = config.n
    if sweep.blocked1 is None or sweep.blocked2 is None:
        raise ValueError("failure_spans needs a facet sweep with spans=True")
    single = np.zeros(n, dtype=bool)
    double = np.zeros((n, n), dtype=bool)
    if n - 1 >= 7:
        _, keep = survivors(n, 1)
        single = (subset_rank(config, keep) == 6) & ~sweep.blocked1
    if n - 2 >= 7:
        lost, keep = survivors(n, 2)
        ok = (subset_rank(config, keep) == 6) & ~sweep.blocked2[lost[:, 0], lost[:, 1]]
        double[lost[:, 0], lost[:, 1]] = ok
        double[lost[:, 1], lost[:, 0]] = ok
    return single, double

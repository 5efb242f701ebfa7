r"""What one chunk of subsets contributes to a CDOP summary, and how parts merge.

:mod:`thrustalloc.cdop_sizes` sweeps the subsets of each size in chunks
(:mod:`thrustalloc.subsets`); each chunk, wherever it runs, returns a
:class:`ChunkStats` of a few kilobytes, and the parts merge in chunk order into the
summary of the size. Everything is exact but the percentiles:

* counts of subsets, of rank-6 ones and of positively spanning ones;
* the smallest and largest CDOP of the counted subsets;
* the ``best`` counted subsets: smallest CDOP first, ties in thruster-index order. The
  order is that of :math:`\mathrm{CDOP}^2 = \sum_{i \in S} \lVert h_i\rVert^2` summed
  exactly, in integers: each :math:`\lVert h_i\rVert^2` is rounded to a multiple of
  :math:`2^{-62}` times their total (:func:`exact_keys`), finer than a float's own
  precision, so subsets whose thrusters have the same norms tie exactly;
* a histogram of :data:`FINE_BINS` equal bins of CDOP between the smallest and the
  largest value a subset of the size can have (:func:`fine_range`), from which the
  percentiles are read to within half a bin;
* the distinct CDOP values with their counts, while there are at most
  :data:`DISTINCT_LIMIT` of them (the grouped table of symmetric layouts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import column_norms_sq
from thrustalloc.full_rank import SweepContext, reaches_rank
from thrustalloc.grouping import unique_counts
from thrustalloc.spanning import HyperplaneTable, subset_positive_span
from thrustalloc.subsets import SubsetChunk

__all__ = [
    "DISTINCT_LIMIT",
    "FINE_BINS",
    "ChunkStats",
    "ListingBlock",
    "StatsContext",
    "chunk_stats",
    "counted_rows",
    "exact_keys",
    "fine_range",
]

#: Bins of the histogram the percentiles are read from (per subset size).
FINE_BINS = 65_536

#: Distinct CDOP values tracked per size for the grouped table; beyond, it is not formed.
DISTINCT_LIMIT = 100_000

Int = NDArray[np.int64]
Float = NDArray[np.float64]


def exact_keys(config: ThrusterConfig) -> Int:
    r"""Integer :math:`\lVert h_i\rVert^2` per thruster: sums of them order CDOP exactly.

    Each is rounded to a multiple of :math:`2^{-62}` times the sum over the layout, so
    any sum of them stays below :math:`2^{63}`.

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> keys = exact_keys(load_config("paper16"))
    >>> len(set(keys.tolist()))  # two kinds of thruster
    2
    """
    sq = column_norms_sq(config)
    total = float(sq.sum())
    if total <= 0:
        return np.zeros(config.n, dtype=np.int64)
    shift = 62 - int(np.ceil(np.log2(total)))
    return np.rint(np.ldexp(sq, shift)).astype(np.int64)


def fine_range(config: ThrusterConfig, size: int) -> tuple[float, float]:
    """The least and greatest CDOP a subset of ``size`` thrusters can have.

    From the ``size`` smallest and largest column norms; the histogram's range.

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> lo, hi = fine_range(load_config("paper16"), 7)
    >>> round(lo, 4), round(hi, 4)
    (2.6981, 2.8496)
    """
    sq = np.sort(column_norms_sq(config))
    return float(np.sqrt(sq[:size].sum())), float(np.sqrt(sq[-size:].sum()))


@dataclass(frozen=True, eq=False)
class StatsContext:
    """Read-only inputs of :func:`chunk_stats`, sent once to each worker.

    Attributes
    ----------
    sweep : SweepContext
        The layout and its rank test.
    table : HyperplaneTable or None
        For the positive-span test (None: spanning subsets are not counted).
    controllable : bool
        Statistics over the positively spanning subsets (else over the rank-6 ones).
    keys : ndarray of int64
        :func:`exact_keys`.
    ranges : dict of int to (float, float)
        :func:`fine_range` of each size.
    best : int
        Best subsets kept per size.
    """

    sweep: SweepContext
    table: HyperplaneTable | None
    controllable: bool
    keys: Int
    ranges: dict[int, tuple[float, float]]
    best: int


@dataclass(frozen=True, eq=False)
class ListingBlock:
    """The counted subsets of one chunk, in thruster-index (lexicographic) order.

    Attributes
    ----------
    size : int
    members : ndarray of int, shape (m, size)
        Thruster indices, ascending along a row.
    cdop : ndarray, shape (m,)
    spanning : ndarray of bool, shape (m,) or None
        None when positive span is not tested.
    """

    size: int
    members: NDArray[np.intp]
    cdop: Float
    spanning: NDArray[np.bool_] | None


@dataclass
class ChunkStats:
    """A chunk's (or merged chunks') contribution to the summary of one size.

    ``spanning`` is None when spanning subsets are not counted; ``distinct`` None once
    there are more than :data:`DISTINCT_LIMIT` distinct values (or they are not
    tracked); ``best`` holds ``(keys, lex ranks, members, cdop, spans)`` of the best
    counted subsets in order; ``rows`` is what the chunk's ``list_rows`` made of its
    :class:`ListingBlock` (not merged).
    """

    size: int
    subsets: int
    rank6: int
    spanning: int | None
    counted: int
    low: float
    high: float
    hist_start: int
    hist: Int
    best: tuple[Int, Int, NDArray[np.intp], Float, NDArray[np.bool_]]
    distinct: tuple[Float, Int] | None
    rows: Any = None

    def merge(self, other: ChunkStats, best: int) -> None:
        """Fold in a later chunk of the same size, keeping the ``best`` best subsets."""
        self.subsets += other.subsets
        self.rank6 += other.rank6
        if self.spanning is not None and other.spanning is not None:
            self.spanning += other.spanning
        self.counted += other.counted
        self.low, self.high = min(self.low, other.low), max(self.high, other.high)
        if len(other.hist):
            if not len(self.hist):
                self.hist_start, self.hist = other.hist_start, other.hist.copy()
            else:
                lo = min(self.hist_start, other.hist_start)
                hi = max(self.hist_start + len(self.hist), other.hist_start + len(other.hist))
                merged = np.zeros(hi - lo, dtype=np.int64)
                merged[self.hist_start - lo : self.hist_start - lo + len(self.hist)] += self.hist
                merged[other.hist_start - lo : other.hist_start - lo + len(other.hist)] += (
                    other.hist
                )
                self.hist_start, self.hist = lo, merged
        both = [np.concatenate([a, b]) for a, b in zip(self.best, other.best, strict=True)]
        order = np.lexsort((both[1], both[0]))[:best]
        self.best = tuple(a[order] for a in both)  # type: ignore[assignment]
        if self.distinct is None or other.distinct is None:
            self.distinct = None
        else:
            v, c = unique_counts(
                np.concatenate([self.distinct[0], other.distinct[0]]),
                np.concatenate([self.distinct[1], other.distinct[1]]),
            )
            self.distinct = (v, c) if len(v) <= DISTINCT_LIMIT else None


def counted_rows(
    ctx: StatsContext, chunk: SubsetChunk
) -> tuple[NDArray[np.intp], NDArray[np.bool_], NDArray[np.bool_] | None, Float]:
    """A chunk's subsets, which reach rank 6, which positively span, and their CDOP.

    Parameters
    ----------
    ctx : StatsContext
        The sweep's context.
    chunk : SubsetChunk
        The subsets.

    Returns
    -------
    subsets : ndarray of int, shape (m, size)
        In the chunk's order.
    rank6 : ndarray of bool, shape (m,)
    spans : ndarray of bool, shape (m,) or None
        None when spanning subsets are not counted.
    cdop : ndarray, shape (m,)
    """
    s = chunk.indices()
    cdop = np.sqrt(ctx.sweep.sq[s].sum(axis=1))
    rank6 = reaches_rank(ctx.sweep, chunk.size, s)
    spans = None
    if ctx.table is not None or ctx.controllable:
        spans = np.zeros(len(s), dtype=bool)
        spans[rank6] = subset_positive_span(
            ctx.sweep.config, s[rank6], table=ctx.table, rank_ok=np.ones(int(rank6.sum()), bool)
        )
    return s, rank6, spans, cdop


def _hist(ctx: StatsContext, size: int, v: Float) -> tuple[int, Int]:
    lo, hi = ctx.ranges[size]
    if len(v) == 0:
        return 0, np.zeros(0, dtype=np.int64)
    if hi <= lo:
        return 0, np.array([len(v)], dtype=np.int64)
    b = np.clip(((v - lo) * (FINE_BINS / (hi - lo))).astype(np.int64), 0, FINE_BINS - 1)
    start = int(b.min())
    return start, np.bincount(b - start).astype(np.int64)


def chunk_stats(
    ctx: StatsContext, task: tuple[SubsetChunk, bool, Callable[[ListingBlock], Any] | None]
) -> ChunkStats:
    """The contribution of one chunk (lex order) to its size's summary.

    Parameters
    ----------
    ctx : StatsContext
        The sweep's context.
    task : (SubsetChunk, bool, callable or None)
        The chunk, whether to return its distinct values, and ``list_rows``: when
        given, ``list_rows(ListingBlock)`` of the chunk's counted subsets is returned
        as ``rows``.

    Returns
    -------
    ChunkStats
    """
    chunk, track, list_rows = task
    s, rank6, spans, cdop = counted_rows(ctx, chunk)
    pop = spans if ctx.controllable and spans is not None else rank6
    idx = np.flatnonzero(pop)
    v = cdop[idx]
    keys = ctx.keys[s[idx]].sum(axis=1) if len(idx) else np.zeros(0, dtype=np.int64)
    if ctx.best == 0:
        cand = np.zeros(0, dtype=np.intp)
    elif len(idx) > ctx.best:
        cut = np.partition(keys, ctx.best - 1)[ctx.best - 1]
        cand = np.flatnonzero(keys <= cut)
    else:
        cand = np.arange(len(idx))
    top = cand[np.argsort(keys[cand], kind="stable")][: ctx.best]  # stable: lex among ties
    flags = spans[idx[top]] if spans is not None else np.zeros(len(top), dtype=bool)
    best: Any = (keys[top], chunk.start + idx[top], s[idx[top]], v[top], flags)
    distinct = None
    if track:
        u, c = np.unique(v, return_counts=True)
        distinct = (u, c.astype(np.int64)) if len(u) <= DISTINCT_LIMIT else None
    start, hist = _hist(ctx, chunk.size, v)
    rows = None
    if list_rows is not None:
        rows = list_rows(
            ListingBlock(chunk.size, s[idx], v, None if spans is None else spans[idx])
        )
    return ChunkStats(
        size=chunk.size,
        subsets=len(s),
        rank6=int(rank6.sum()),
        spanning=None if spans is None else int(spans.sum()),
        counted=len(idx),
        low=float(v.min()) if len(v) else np.inf,
        high=float(v.max()) if len(v) else -np.inf,
        hist_start=start,
        hist=hist,
        best=best,
        distinct=distinct,
        rows=rows,
    )

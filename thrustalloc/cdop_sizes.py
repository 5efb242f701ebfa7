r"""CDOP of every subset of each size, summarised for a person to read, in bounded memory.

For each subset size, ``iter_cdop_summaries`` gives a :class:`SizeSummary`: how
many subsets have rank 6 and how many positively span R^6, the smallest CDOP, its
percentiles and largest, a histogram, the best subsets (smallest CDOP) by name, and
the grouped table of the paper's Table 2 (each distinct CDOP with its count) where the
values repeat. The statistics are over the rank-6 subsets, or over the positively
spanning ones with ``controllable=True``.

The subsets are swept in chunks (:mod:`thrustalloc.subsets`), in-process or on Dask
(:mod:`thrustalloc.parallel`); a chunk returns a :class:`~thrustalloc.cdop_stats.ChunkStats`
of a few hundred kilobytes, so memory does not grow with the number of subsets:

* counts, minimum, maximum and the best subsets are exact (ties in CDOP are listed in
  thruster-index order, see :mod:`thrustalloc.cdop_stats`);
* percentiles are read from a histogram of
  :data:`~thrustalloc.cdop_stats.FINE_BINS` equal bins between the least and the
  greatest CDOP a subset of the size can have: the value reported is the middle of the
  bin that holds the order statistic, so it is within half a bin
  (:attr:`SizeSummary.percentile_error`) of the exact percentile
  (``numpy.percentile(values, p, method="inverted_cdf")``, the smallest value with
  at least ``p`` % of the subsets at or below it);
* the grouped table is formed while a size has at most
  :data:`~thrustalloc.cdop_stats.DISTINCT_LIMIT` distinct values, exactly as
  :func:`~thrustalloc.subset_search.cdop_groups` groups them, and shown when it has at
  most ``max_groups`` groups (:data:`MAX_GROUPS`): paper16's sizes have 1-7, a generic
  layout one per subset.

Positive span is tested exactly (``subset_positive_span``)
for layouts whose hyperplane table can be built (up to about 50 thrusters); beyond,
spanning subsets are not counted (``spanning`` is None) unless ``controllable=True``,
which tests each subset by linear programming.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.cdop_stats import (
    FINE_BINS,
    ChunkStats,
    ListingBlock,
    StatsContext,
    chunk_stats,
    exact_keys,
    fine_range,
)
from thrustalloc.config import ThrusterConfig
from thrustalloc.grouping import GroupChain
from thrustalloc.parallel import ChunkRunner, resolve_scheduler
from thrustalloc.subsets import DEFAULT_CHUNK, iter_subset_chunks
from thrustalloc.sweep_tables import sweep_tables
from thrustalloc.sweeps import CdopGroup, check_sizes
from thrustalloc.validate import parse_int

__all__ = [
    "BEST",
    "BINS",
    "MAX_GROUPS",
    "PERCENTILES",
    "BestSubset",
    "SizeSummary",
    "cdop_summary",
    "iter_cdop_summaries",
]

#: Percentiles of each size's CDOP.
PERCENTILES = (5, 25, 50, 75, 95)

#: Best subsets listed per size by default.
BEST = 5

#: Bins of the histogram shown per size by default.
BINS = 20

#: Largest number of CDOP groups of a size for which the grouped table is shown.
MAX_GROUPS = 64


@dataclass(frozen=True)
class BestSubset:
    """One of the best subsets of a size: smallest CDOP first.

    Attributes
    ----------
    rank : int
        1 for the best.
    cdop : float
    indices : tuple of int
        Thruster indices, ascending.
    names : tuple of str
        Their names.
    spanning : bool or None
        Positively spans R^6 (None when not tested).
    """

    rank: int
    cdop: float
    indices: tuple[int, ...]
    names: tuple[str, ...]
    spanning: bool | None


@dataclass(frozen=True)
class SizeSummary:
    """The CDOP of every subset of one size, summarised (see the module docstring).

    Attributes
    ----------
    size : int
        Thrusters per subset.
    subsets : int
        Subsets of this size, C(n, size).
    rank6 : int
        Subsets whose D has rank 6.
    spanning : int or None
        Subsets that positively span R^6 (None: not counted, the layout is too large).
    counted : str
        What the statistics are over: ``"rank6"`` or ``"spanning"``.
    count : int
        Subsets the statistics are over.
    cdop_min, cdop_max : float or None
        Exact; None when ``count`` is 0.
    percentiles : dict of int to float
        :data:`PERCENTILES`, within ``percentile_error``.
    percentile_error : float
        Half a bin of the fine histogram, in CDOP units.
    histogram : (edges, counts)
        ``bins`` bins or fewer, edges ascending; exact counts.
    best : tuple of BestSubset
    groups : tuple of CdopGroup or None
        Each distinct CDOP with its count, when there are at most ``max_groups``.
    distinct_groups : int or None
        Number of CDOP groups; None when more than ``DISTINCT_LIMIT`` distinct values.
    """

    size: int
    subsets: int
    rank6: int
    spanning: int | None
    counted: str
    count: int
    cdop_min: float | None
    cdop_max: float | None
    percentiles: dict[int, float]
    percentile_error: float
    histogram: tuple[NDArray[np.float64], NDArray[np.int64]]
    best: tuple[BestSubset, ...]
    groups: tuple[CdopGroup, ...] | None
    distinct_groups: int | None


def _empty(k: int, subsets: int, rank6: int, counted: str, spanning: int | None) -> SizeSummary:
    """The summary of a size with no subset to count."""
    return SizeSummary(
        k, subsets, rank6, spanning, counted, 0, None, None, {}, 0.0,
        (np.zeros(0), np.zeros(0, dtype=np.int64)), (), (), 0,
    )  # fmt: skip


def _histogram(
    st: ChunkStats, lo: float, hi: float, bins: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Fine bins grouped into at most ``bins`` bins of whole fine bins; exact counts."""
    if hi <= lo:
        return np.array([st.low, st.high]), np.array([st.counted], dtype=np.int64)
    width = (hi - lo) / FINE_BINS
    nz = np.flatnonzero(st.hist)
    first, last = int(nz[0]), int(nz[-1])
    per = -(-(last - first + 1) // bins)
    counts = np.add.reduceat(st.hist[first : last + 1], np.arange(0, last - first + 1, per))
    starts = st.hist_start + first + per * np.arange(len(counts) + 1)
    edges = lo + width * starts.astype(float)
    edges[0], edges[-1] = min(edges[0], st.low), max(min(edges[-1], hi), st.high)
    return edges, counts.astype(np.int64)


def _percentiles(st: ChunkStats, lo: float, hi: float) -> tuple[dict[int, float], float]:
    if hi <= lo:
        return dict.fromkeys(PERCENTILES, st.low), 0.0
    width = (hi - lo) / FINE_BINS
    cum = np.cumsum(st.hist)
    out = {}
    for p in PERCENTILES:
        r = max(1, -(-p * st.counted // 100))  # 1-based order statistic
        b = st.hist_start + int(np.searchsorted(cum, r))
        out[p] = float(min(max(lo + width * (b + 0.5), st.low), st.high))
    return out, width / 2


def _summary(
    config: ThrusterConfig, st: ChunkStats, ctx: StatsContext, bins: int, max_groups: int
) -> SizeSummary:
    k = st.size
    counted = "spanning" if ctx.controllable else "rank6"
    if st.counted == 0:
        return _empty(k, st.subsets, st.rank6, counted, st.spanning)
    lo, hi = ctx.ranges[k]
    pct, err = _percentiles(st, lo, hi)
    _, _, members, values, flags = st.best
    best = tuple(
        BestSubset(
            r + 1,
            float(values[r]),
            tuple(int(i) for i in members[r]),
            tuple(config.names[int(i)] for i in members[r]),
            None if st.spanning is None else bool(flags[r]),
        )
        for r in range(len(values))
    )
    groups: tuple[CdopGroup, ...] | None = None
    distinct = None
    if st.distinct is not None:
        chain = GroupChain()
        parts = [chain.feed(*st.distinct), chain.close()]
        found = tuple(
            CdopGroup(k, v, c)
            for vs, cs in parts
            for v, c in zip(vs.tolist(), cs.tolist(), strict=True)
        )
        distinct = len(found)
        groups = found if distinct <= max_groups else None
    return SizeSummary(
        k, st.subsets, st.rank6, st.spanning, counted, st.counted, st.low, st.high, pct, err,
        _histogram(st, lo, hi, bins), best, groups, distinct,
    )  # fmt: skip


def iter_cdop_summaries(
    config: ThrusterConfig,
    sizes: Iterable[int],
    *,
    controllable: bool = False,
    best: int = BEST,
    bins: int = BINS,
    max_groups: int = MAX_GROUPS,
    chunk: int = DEFAULT_CHUNK,
    scheduler: Any = None,
    progress: bool | None = None,
    list_rows: Callable[[ListingBlock], Any] | None = None,
    on_rows: Callable[[Any], None] | None = None,
) -> Iterator[SizeSummary]:
    """Summarise the CDOP of every subset of each size, one size at a time.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sizes : iterable of int
        Subset sizes, each in ``1..n``.
    controllable : bool
        Statistics over the positively spanning subsets (else over the rank-6 ones).
    best : int
        Best subsets listed per size (0: none).
    bins : int
        Most bins of each histogram.
    max_groups : int
        Largest number of CDOP groups for which the grouped table is given (0: never).
    chunk : int
        Subsets per chunk (memory per chunk ~ 200 bytes per subset).
    scheduler, progress
        Where the chunks run and whether to show progress (:mod:`thrustalloc.parallel`).
    list_rows, on_rows : callable, optional
        The per-subset listing, streamed: ``list_rows`` (picklable, for Dask) turns
        each chunk's counted subsets, a :class:`~thrustalloc.cdop_stats.ListingBlock`,
        into something (text, say) where the chunk runs; ``on_rows`` gets it here, in
        chunk order (by size, then thruster indices), before the size's summary is
        yielded.

    Yields
    ------
    SizeSummary
        One per size, ascending.

    Raises
    ------
    OptionError
        For a size outside ``1..n``, a count that is not an integer in range, or a
        scheduler that is not one (all checked before any work).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> s = next(iter_cdop_summaries(ta.load_config("paper16"), [8], best=1))
    >>> s.subsets, s.rank6, s.spanning, round(s.cdop_min, 4), s.distinct_groups
    (12870, 7680, 4, 2.9257, 5)
    >>> s.best[0].names
    ('T1', 'T2', 'T3', 'T5', 'T6', 'T9', 'T10', 'T11')
    """
    sizes = check_sizes(sizes, config.n)
    opts = (
        parse_int(best, "best", minimum=0),
        parse_int(bins, "bins"),
        parse_int(max_groups, "max_groups", minimum=0),
        parse_int(chunk, "chunk size"),
    )
    where = resolve_scheduler(scheduler)
    listing = (list_rows, on_rows) if list_rows is not None and on_rows is not None else None
    return _summaries(config, sizes, controllable, opts, where, progress, listing)


def _summaries(
    config: ThrusterConfig,
    sizes: list[int],
    controllable: bool,
    opts: tuple[int, int, int, int],
    where: Any,
    progress: bool | None,
    listing: tuple[Callable[[ListingBlock], Any], Callable[[Any], None]] | None,
) -> Iterator[SizeSummary]:
    best, bins, max_groups, chunk = opts
    list_rows = None if listing is None else listing[0]
    n = config.n
    counted = "spanning" if controllable else "rank6"
    wide = [k for k in sizes if k >= 6]
    with ChunkRunner(where) as runner:
        ctx, table = (
            sweep_tables(config, wide, runner, progress=progress) if wide else (None, None)
        )
        if ctx is None:
            for k in sizes:
                yield _empty(k, comb(n, k), 0, counted, 0)
            return
        sctx = StatsContext(
            ctx, table, controllable, exact_keys(config),
            {k: fine_range(config, k) for k in wide}, best,
        )  # fmt: skip
        for k in sizes:
            if k < 6:
                yield _empty(k, comb(n, k), 0, counted, 0)
                continue
            track = [True]

            def tasks(size: int = k, flag: list[bool] = track) -> Iterator[Any]:
                for part in iter_subset_chunks(n, size, chunk):
                    yield part, flag[0], list_rows

            st: ChunkStats | None = None
            for part in runner.imap(
                chunk_stats,
                tasks(),
                context=sctx,
                total=comb(n, k),
                weight=lambda t: len(t[0]),
                progress=progress,
                desc=f"{k}-subsets of {n}",
                unit="subset",
            ):
                if listing is not None:
                    listing[1](part.rows)
                    part.rows = None
                if st is None:
                    st = part
                else:
                    st.merge(part, best)
                track[0] = st.distinct is not None
            if st is not None:  # a size has at least one chunk
                yield _summary(config, st, sctx, bins, max_groups)


def cdop_summary(config: ThrusterConfig, sizes: Iterable[int], **kwargs: Any) -> list[SizeSummary]:
    """``iter_cdop_summaries`` as a list (same arguments).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> found = cdop_summary(ta.load_config("paper16"), [6, 7])
    >>> [(s.size, s.rank6, s.distinct_groups) for s in found]
    [(6, 1024, 3), (7, 4096, 4)]
    """
    return list(iter_cdop_summaries(config, sizes, **kwargs))

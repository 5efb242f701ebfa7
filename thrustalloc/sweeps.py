r"""Per-subset sweeps in bounded memory: CDOP groups of every subset of given sizes.

``thrustalloc cdop`` asks, for each subset size, for every distinct CDOP value among the
subsets that have rank 6 (or positively span R^6) and how many subsets share it. There
are :math:`\binom{n}{k}` subsets (11 million of sizes 7-9 for 28 thrusters), so the sweep
runs in chunks (:mod:`thrustalloc.subsets`) and never holds them all:

1. **Which subsets count.** CDOP needs no SVD: :math:`\mathrm{CDOP}^2 = \sum_{i\in S}
   \lVert h_i\rVert^2`. Nor does the rank test: a layout of rank 6 has a subset of rank
   < 6 iff the subset lies in a hyperplane spanned by 5 columns of ``D``, so the
   rank-deficient subsets are exactly the subsets of the *zero sets* of the facet table
   (the columns on each such hyperplane), listed once (:mod:`thrustalloc.full_rank`).
   Generic layouts have none of 6 or more thrusters; symmetric ones have a few thousand.
   Only the positive-span test (``controllable=True``) is evaluated per subset
   (``subset_positive_span``).
2. **Counting.** Each chunk returns its distinct CDOP values with counts. The driver
   keeps at most :data:`SPILL` of them in memory and writes sorted runs to a temporary
   directory beyond that; the groups are then formed bucket by bucket of value (each at
   most :data:`SPILL` values), chaining consecutive values closer than
   ``CDOP_GROUP_RTOL`` exactly as the all-in-memory grouping does, across buckets too
   (:mod:`thrustalloc.grouping`).

Memory is bounded by a few chunks in flight plus :data:`SPILL` values (about 300 MB at
the defaults) for any layout size; a run of millions of *distinct* values (a generic
layout has one per subset) uses temporary disk space, 16 bytes a value. Each size is
computed and reported on its own, so a long run can be split by size and resumed.
"""

from __future__ import annotations

import operator
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError
from thrustalloc.full_rank import SweepContext, reaches_rank, sweep_context
from thrustalloc.grouping import GroupChain, SortedRuns
from thrustalloc.parallel import ChunkRunner, parse_positive_int, progress_bar
from thrustalloc.spanning import hyperplane_table_or_none, subset_positive_span
from thrustalloc.subsets import DEFAULT_CHUNK, SubsetChunk, iter_subset_chunks

__all__ = [
    "SPILL",
    "CdopGroup",
    "check_sizes",
    "iter_cdop_blocks",
    "iter_cdop_groups",
]

#: Distinct CDOP values held in memory before sorted runs go to disk (16 bytes each).
SPILL = 2_000_000


@dataclass(frozen=True)
class CdopGroup:
    """Full-rank subsets of one size that share one CDOP value (a column of Table 2).

    Attributes
    ----------
    size : int
        Thrusters in each subset.
    cdop : float
        The group's CDOP (its smallest value, within ``CDOP_GROUP_RTOL``).
    subsets : int
        Subsets in the group.
    """

    size: int
    cdop: float
    subsets: int


def check_sizes(sizes: Iterable[int], n: int) -> list[int]:
    """Sorted distinct subset sizes, each an integer in ``1..n``, or :class:`OptionError`."""
    out = []
    for s in sizes:
        try:
            k = operator.index(s)
        except TypeError:
            raise OptionError(f"subset size {s!r}: expected an integer") from None
        if not 1 <= k <= n:
            raise OptionError(f"subset size {k}: must be between 1 and {n} (the layout's size)")
        out.append(k)
    if not out:
        raise OptionError("no subset sizes given")
    return sorted(set(out))


# --------------------------------------------------------------------------- per chunk
def _chunk_values(
    ctx: SweepContext, chunk: SubsetChunk
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distinct CDOP values (sorted) of the subsets of one chunk that count, with counts."""
    s = chunk.indices()
    values = np.sqrt(ctx.sq[s].sum(axis=1))
    keep = reaches_rank(ctx, chunk.size, s)
    if ctx.controllable:
        ok = np.zeros(len(s), dtype=bool)
        ok[keep] = subset_positive_span(
            ctx.config, s[keep], table=ctx.table, rank_ok=np.ones(int(keep.sum()), bool)
        )
        keep = ok
    v, c = np.unique(values[keep], return_counts=True)
    return v, c.astype(np.int64)


# --------------------------------------------------------------------------- driver
def iter_cdop_blocks(
    config: ThrusterConfig,
    sizes: Iterable[int],
    *,
    rank: int = 6,
    controllable: bool = False,
    chunk: int = DEFAULT_CHUNK,
    scheduler: Any = None,
    progress: bool | None = None,
    spill: int = SPILL,
    tmpdir: str | None = None,
) -> Iterator[tuple[int, NDArray[np.float64], NDArray[np.int64]]]:
    """Stream the CDOP groups of each subset size as arrays (see the module docstring).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sizes : iterable of int
        Subset sizes, each in ``1..n``.
    rank : int
        Rank a subset's ``D`` must reach to count (6: full rank).
    controllable : bool
        Count only subsets that positively span R^6.
    chunk : int
        Subsets per chunk (memory per chunk ~ 200 bytes per subset).
    scheduler, progress
        Where the chunks run and whether to show progress (:mod:`thrustalloc.parallel`).
    spill : int
        Distinct values held in memory before they go to temporary files.
    tmpdir : str, optional
        Where temporary files go (default: the system's temporary directory).

    Yields
    ------
    size : int
    cdop : ndarray, shape (m,)
        CDOP of each group (its smallest value), ascending within the size.
    subsets : ndarray of int64, shape (m,)
        Subsets in each group. Blocks come by size, then CDOP; together they are
        :func:`~thrustalloc.subset_search.cdop_groups` (or ``controllable_cdop_groups``).

    Raises
    ------
    OptionError
        For a size outside ``1..n``, a chunk or spill that is not a positive integer, or
        a scheduler that is not one (checked before any work).
    """
    from thrustalloc.parallel import resolve_scheduler

    sizes = check_sizes(sizes, config.n)
    chunk = parse_positive_int(chunk, "chunk size")
    spill = parse_positive_int(spill, "spill")
    where = resolve_scheduler(scheduler)
    return _groups(config, sizes, rank, controllable, chunk, where, progress, spill, tmpdir)


def iter_cdop_groups(
    config: ThrusterConfig, sizes: Iterable[int], **kwargs: Any
) -> Iterator[CdopGroup]:
    """Stream the CDOP groups of each subset size, one :class:`CdopGroup` at a time.

    Takes the arguments of :func:`iter_cdop_blocks` (checked before any work) and
    yields its rows by size, then CDOP: the same groups as
    :func:`~thrustalloc.subset_search.cdop_groups`, without holding them all.
    """
    blocks = iter_cdop_blocks(config, sizes, **kwargs)

    def rows() -> Iterator[CdopGroup]:
        for size, values, counts in blocks:
            for v, c in zip(values.tolist(), counts.tolist(), strict=True):
                yield CdopGroup(size, v, c)

    return rows()


def _groups(
    config: ThrusterConfig,
    sizes: list[int],
    rank: int,
    controllable: bool,
    chunk: int,
    scheduler: Any,
    progress: bool | None,
    spill: int,
    tmpdir: str | None,
) -> Iterator[tuple[int, NDArray[np.float64], NDArray[np.int64]]]:
    n = config.n
    need = 7 if controllable else rank
    sizes = [k for k in sizes if k >= need]
    if not sizes:
        return
    table = hyperplane_table_or_none(config) if controllable else None
    ctx = sweep_context(config, sizes, rank=rank, controllable=controllable, table=table)
    if ctx is None:
        return
    with ChunkRunner(scheduler) as runner:
        for k in sizes:
            runs = SortedRuns(spill, tmpdir)
            try:
                for v, c in runner.imap(
                    _chunk_values,
                    iter_subset_chunks(n, k, chunk),
                    context=ctx,
                    total=comb(n, k),
                    weight=len,
                    progress=progress,
                    desc=f"{k}-subsets of {n}",
                    unit="subset",
                ):
                    runs.add(v, c)
                chain = GroupChain()
                bar = progress_bar(
                    runs.total, f"{k}-subsets: grouping", progress=progress, unit="value"
                )
                with bar:
                    for v, c in runs.buckets():
                        values, counts = chain.feed(v, c)
                        if len(values):
                            yield k, values, counts
                        bar.update(len(v))
                values, counts = chain.close()
                if len(values):
                    yield k, values, counts
            finally:
                runs.close()

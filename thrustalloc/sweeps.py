r"""Per-subset sweeps in bounded memory: CDOP groups of every subset of given sizes.

``thrustalloc cdop`` asks, for each subset size, for every distinct CDOP value among the
subsets that have rank 6 (or positively span R^6) and how many subsets share it. There
are :math:`\binom{n}{k}` subsets (11 million of sizes 7-9 for 28 thrusters), so the sweep
runs in chunks (:mod:`thrustalloc.subsets`) and never holds them all:

1. **Which subsets count.** CDOP needs no SVD: :math:`\mathrm{CDOP}^2 = \sum_{i\in S}
   \lVert h_i\rVert^2`. Nor does the rank test: a layout of rank 6 has a subset of rank
   < 6 iff the subset lies in a hyperplane spanned by 5 columns of ``D``, so the
   rank-deficient subsets are exactly the subsets of the *zero sets* of the facet table
   (the columns on each such hyperplane), listed once. Generic layouts have none of 6 or
   more thrusters; symmetric ones have a few thousand. Only the positive-span test
   (``controllable=True``) is evaluated per subset (:func:`subset_positive_span`).
2. **Counting.** Each chunk returns its distinct CDOP values with counts. The driver
   keeps at most :data:`SPILL` of them in memory and writes sorted runs to a temporary
   directory beyond that; the groups are then formed bucket by bucket of value (each at
   most :data:`SPILL` values), chaining consecutive values closer than
   ``CDOP_GROUP_RTOL`` exactly as the all-in-memory grouping does, across buckets too.

Memory is bounded by a few chunks in flight plus :data:`SPILL` values (about 300 MB at
the defaults) for any layout size; a run of millions of *distinct* values (a generic
layout has one per subset) uses temporary disk space, 16 bytes a value. Each size is
computed and reported on its own, so a long run can be split by size and resumed.
"""

from __future__ import annotations

import operator
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from math import comb
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import (
    CDOP_GROUP_RTOL,
    RANK_RTOL,
    SIDE_RTOL,
    CdopGroup,
    HyperplaneTable,
    _table_or_none,
    column_norms_sq,
    subset_positive_span,
    subset_rank,
)
from thrustalloc.errors import OptionError
from thrustalloc.parallel import ChunkRunner, parse_positive_int, progress_bar
from thrustalloc.subsets import DEFAULT_CHUNK, SubsetChunk, bit_masks, iter_subset_chunks

__all__ = [
    "MAX_DEFICIENT",
    "SPILL",
    "CdopGroup",
    "check_sizes",
    "deficient_subsets",
    "iter_cdop_blocks",
    "iter_cdop_groups",
]

#: Distinct CDOP values held in memory before sorted runs go to disk (16 bytes each).
SPILL = 2_000_000

#: Largest number of rank-deficient subsets of one size listed from the zero sets; above
#: it (very degenerate layouts) the rank is tested per subset by SVD instead.
MAX_DEFICIENT = 2_000_000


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


# --------------------------------------------------------------------------- zero sets
def _zero_sets(config: ThrusterConfig, chunk: int = 20_000) -> NDArray[np.uint64] | None:
    """Bit masks of the columns on each hyperplane spanned by 5 columns (>= 6 of them).

    None when the layout has more than 64 thrusters (masks do not fit).
    """
    from thrustalloc.facets import facet_chunk

    n = config.n
    if n > 64:
        return None
    scale = RANK_RTOL * float(np.linalg.norm(config.D, 2))
    tol = SIDE_RTOL * float(np.sqrt(column_norms_sq(config).max()))
    bits = np.left_shift(np.uint64(1), np.arange(n, dtype=np.uint64))
    found: list[NDArray[np.uint64]] = []
    for part in iter_subset_chunks(n, 5, chunk, order="colex"):
        fc = facet_chunk(config, part)
        on = np.abs(fc.side[fc.sv5 > scale]) <= tol  # (m, n)
        on = on[on.sum(axis=1) >= 6]
        if len(on):
            found.append(np.unique(np.bitwise_or.reduce(np.where(on, bits, 0), axis=1)))
    if not found:
        return np.zeros(0, dtype=np.uint64)
    return np.unique(np.concatenate(found))


def deficient_subsets(
    config: ThrusterConfig, size: int, zero_sets: NDArray[np.uint64]
) -> NDArray[np.uint64] | None:
    """Sorted bit masks of every ``size``-subset of rank < 6 (layout of rank 6, ``size`` >= 6).

    Each lies in the zero set of some facet hyperplane. None when there would be more
    than :data:`MAX_DEFICIENT` (test per subset then).
    """
    from itertools import combinations

    counts = np.bitwise_count(zero_sets).astype(np.int64)
    wanted = zero_sets[counts >= size]
    if sum(comb(int(c), size) for c in counts[counts >= size]) > 4 * MAX_DEFICIENT:
        return None
    parts = []
    for z in wanted:
        members = [i for i in range(config.n) if int(z) >> i & 1]
        local = np.array(list(combinations(members, size)), dtype=np.intp)
        parts.append(bit_masks(local))
    if not parts:
        return np.zeros(0, dtype=np.uint64)
    out = np.unique(np.concatenate(parts))
    return None if len(out) > MAX_DEFICIENT else out


# --------------------------------------------------------------------------- per chunk
@dataclass(frozen=True, eq=False)
class _Context:
    """Read-only inputs of the chunk function, sent once to each worker."""

    config: ThrusterConfig
    sq: NDArray[np.float64]
    rank: int
    controllable: bool
    structural: bool
    deficient: dict[int, NDArray[np.uint64]] = field(default_factory=dict)
    table: HyperplaneTable | None = None


def _chunk_values(
    ctx: _Context, chunk: SubsetChunk
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distinct CDOP values (sorted) of the subsets of one chunk that count, with counts."""
    s = chunk.indices()
    values = np.sqrt(ctx.sq[s].sum(axis=1))
    keep = _keep_rank6(ctx, chunk.size, s)
    if ctx.controllable:
        ok = np.zeros(len(s), dtype=bool)
        ok[keep] = subset_positive_span(
            ctx.config, s[keep], table=ctx.table, rank_ok=np.ones(int(keep.sum()), bool)
        )
        keep = ok
    v, c = np.unique(values[keep], return_counts=True)
    return v, c.astype(np.int64)


def _keep_rank6(ctx: _Context, size: int, s: NDArray[np.intp]) -> NDArray[np.bool_]:
    """Which subsets (rows) reach the context's rank: listed deficient ones out, or by SVD."""
    if not ctx.structural:
        return subset_rank(ctx.config, s) >= ctx.rank
    keep = np.ones(len(s), dtype=bool)
    deficient = ctx.deficient.get(size)
    if deficient is not None and len(deficient):
        masks = bit_masks(s)
        j = np.minimum(np.searchsorted(deficient, masks), len(deficient) - 1)
        keep = deficient[j] != masks
    return keep


def _rank6_context(
    config: ThrusterConfig,
    sizes: list[int],
    *,
    rank: int = 6,
    controllable: bool = False,
    table: HyperplaneTable | None = None,
) -> _Context | None:
    """The chunk context for these sizes (None when the layout's rank is below ``rank``)."""
    n = config.n
    if int(subset_rank(config, np.arange(n)[None, :])[0]) < rank:
        return None
    structural = rank == 6 and n <= 64
    deficient: dict[int, NDArray[np.uint64]] = {}
    if structural:
        zero = _zero_sets(config)
        for k in sizes:
            d = None if zero is None else deficient_subsets(config, k, zero)
            if d is None:
                structural = False
                break
            deficient[k] = d
    return _Context(
        config=config,
        sq=column_norms_sq(config),
        rank=rank,
        controllable=controllable,
        structural=structural,
        deficient=deficient if structural else {},
        table=table,
    )


# --------------------------------------------------------------------------- grouping
class _Runs:
    """Sorted (value, count) runs: in memory up to ``SPILL`` values, then on disk."""

    def __init__(self, spill: int, tmpdir: str | None) -> None:
        self.spill = spill
        self.buffer: list[tuple[NDArray[np.float64], NDArray[np.int64]]] = []
        self.held = 0
        self.files: list[tuple[Path, Path]] = []
        self._tmpdir = tmpdir
        self._dir: tempfile.TemporaryDirectory[str] | None = None
        self.total = 0

    def add(self, v: NDArray[np.float64], c: NDArray[np.int64]) -> None:
        if len(v) == 0:
            return
        self.buffer.append((v, c))
        self.held += len(v)
        self.total += len(v)
        if self.held > self.spill:
            self._flush()

    def _merged(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        if not self.buffer:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        v = np.concatenate([b[0] for b in self.buffer])
        c = np.concatenate([b[1] for b in self.buffer])
        self.buffer, self.held = [], 0
        return _unique_counts(v, c)

    def _flush(self) -> None:
        v, c = self._merged()
        if len(v) == 0:
            return
        if self._dir is None:
            self._dir = tempfile.TemporaryDirectory(prefix="thrustalloc-cdop-", dir=self._tmpdir)
        k = len(self.files)
        pv, pc = Path(self._dir.name) / f"v{k}.npy", Path(self._dir.name) / f"c{k}.npy"
        np.save(pv, v)
        np.save(pc, c)
        self.files.append((pv, pc))

    def buckets(self) -> Iterator[tuple[NDArray[np.float64], NDArray[np.int64]]]:
        """Sorted distinct values with counts, in value order, at most ~``spill`` at once."""
        if not self.files:
            v, c = self._merged()
            if len(v):
                yield v, c
            return
        self._flush()
        # bucket edges from the runs' own quantiles: each bucket holds <= ~spill values
        sizes, probes = [], []
        for v, _ in self._maps():
            sizes.append(len(v))
            probes.append(np.array(v[np.linspace(0, len(v) - 1, 64).astype(int)]))
        pieces = max(1, -(-sum(sizes) // self.spill))
        edges = np.unique(np.quantile(np.concatenate(probes), np.linspace(0, 1, pieces + 1)[1:-1]))
        lo = -np.inf
        for hi in [*edges.tolist(), np.inf]:
            vs, cs = [], []
            # mapped afresh per bucket, so pages read do not stay resident
            for v, c in self._maps():
                a, b = np.searchsorted(v, lo, "left"), np.searchsorted(v, hi, "left")
                vs.append(np.array(v[a:b]))
                cs.append(np.array(c[a:b]))
                del v, c
            lo = hi
            bv, bc = _unique_counts(np.concatenate(vs), np.concatenate(cs))
            del vs, cs
            if len(bv):
                yield bv, bc

    def _maps(self) -> Iterator[tuple[NDArray[np.float64], NDArray[np.int64]]]:
        for pv, pc in self.files:
            yield np.load(pv, mmap_mode="r"), np.load(pc, mmap_mode="r")

    def close(self) -> None:
        if self._dir is not None:
            self._dir.cleanup()
            self._dir = None


def _unique_counts(
    v: NDArray[np.float64], c: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    u, inverse = np.unique(v, return_inverse=True)
    return u, np.bincount(inverse, weights=c, minlength=len(u)).astype(np.int64)


class _Chain:
    """Group sorted values as ``diagnostics._group`` does, fed bucket by bucket.

    A group is a run of sorted values, each within ``CDOP_GROUP_RTOL`` of the one
    before; it is reported by its smallest value. The open group is carried across
    buckets, so the groups do not depend on where the buckets are cut.
    """

    def __init__(self) -> None:
        self.first: float | None = None  # smallest value of the open group
        self.last = 0.0
        self.count = 0

    def feed(self, v: NDArray[np.float64], c: NDArray[np.int64]) -> _Block:
        """The groups that are complete once these values (above all before) are in."""
        if len(v) == 0:
            return _EMPTY
        gap = np.empty(len(v), dtype=bool)
        gap[1:] = np.diff(v) > CDOP_GROUP_RTOL * v[1:]
        gap[0] = self.first is None or v[0] - self.last > CDOP_GROUP_RTOL * v[0]
        self.last = float(v[-1])
        starts = np.flatnonzero(gap)
        if len(starts) == 0:
            self.count += int(c.sum())
            return _EMPTY
        sums = np.add.reduceat(c, starts)
        values, counts = v[starts[:-1]], sums[:-1]
        if self.first is not None:
            head = self.count + int(c[: starts[0]].sum())
            values = np.concatenate([[self.first], values])
            counts = np.concatenate([[head], counts])
        self.first, self.count = float(v[starts[-1]]), int(sums[-1])
        return values, counts.astype(np.int64)

    def close(self) -> _Block:
        """The open group, if any."""
        if self.first is None:
            return _EMPTY
        out = np.array([self.first]), np.array([self.count], dtype=np.int64)
        self.first = None
        return out


_Block = tuple[NDArray[np.float64], NDArray[np.int64]]
_EMPTY: _Block = (np.zeros(0), np.zeros(0, dtype=np.int64))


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
        :func:`~thrustalloc.diagnostics.cdop_groups` (or ``controllable_cdop_groups``).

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
    :func:`~thrustalloc.diagnostics.cdop_groups`, without holding them all.
    """
    blocks = iter_cdop_blocks(config, sizes, **kwargs)

    def rows() -> Iterator[CdopGroup]:
        for size, values, counts in blocks:
            for v, c in zip(values.tolist(), counts.tolist()):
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
    table = _table_or_none(config) if controllable else None
    ctx = _rank6_context(config, sizes, rank=rank, controllable=controllable, table=table)
    if ctx is None:
        return
    with ChunkRunner(scheduler) as runner:
        for k in sizes:
            runs = _Runs(spill, tmpdir)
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
                chain = _Chain()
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

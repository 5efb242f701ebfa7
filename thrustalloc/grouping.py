"""Distinct values with counts in bounded memory, and their grouping by closeness.

A sweep over millions of subsets returns, chunk by chunk, sorted distinct values with
counts. :class:`SortedRuns` holds them in memory up to a bound and writes sorted runs to
a temporary directory beyond it, then gives them back merged, bucket by bucket of value
(each bucket at most about the bound). :class:`GroupChain` groups the values, fed bucket
by bucket, chaining consecutive values closer than
:data:`~thrustalloc.diagnostics.CDOP_GROUP_RTOL` across buckets too, so the groups do
not depend on where the buckets are cut.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from thrustalloc.diagnostics import CDOP_GROUP_RTOL

__all__ = ["EMPTY", "Block", "GroupChain", "SortedRuns", "unique_counts"]

#: Sorted values with their counts.
Block = tuple[NDArray[np.float64], NDArray[np.int64]]

#: A block of no values.
EMPTY: Block = (np.zeros(0), np.zeros(0, dtype=np.int64))


class SortedRuns:
    """Sorted (value, count) runs: in memory up to ``spill`` values, then on disk.

    Parameters
    ----------
    spill : int
        Distinct values held in memory before a sorted run goes to a temporary file.
    tmpdir : str, optional
        Where temporary files go (default: the system's temporary directory).
    """

    def __init__(self, spill: int, tmpdir: str | None) -> None:
        self.spill = spill
        self.buffer: list[tuple[NDArray[np.float64], NDArray[np.int64]]] = []
        self.held = 0
        self.files: list[tuple[Path, Path]] = []
        self._tmpdir = tmpdir
        self._dir: tempfile.TemporaryDirectory[str] | None = None
        self.total = 0

    def add(self, v: NDArray[np.float64], c: NDArray[np.int64]) -> None:
        """Take sorted distinct values ``v`` with counts ``c`` (one chunk's)."""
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
        return unique_counts(v, c)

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
            bv, bc = unique_counts(np.concatenate(vs), np.concatenate(cs))
            del vs, cs
            if len(bv):
                yield bv, bc

    def _maps(self) -> Iterator[tuple[NDArray[np.float64], NDArray[np.int64]]]:
        for pv, pc in self.files:
            yield np.load(pv, mmap_mode="r"), np.load(pc, mmap_mode="r")

    def close(self) -> None:
        """Remove the temporary files."""
        if self._dir is not None:
            self._dir.cleanup()
            self._dir = None


def unique_counts(v: NDArray[np.float64], c: NDArray[np.int64]) -> Block:
    """Merge repeated values, adding their counts.

    Parameters
    ----------
    v : ndarray
        Values, in any order, repeats allowed.
    c : ndarray of int
        Count of each value.

    Returns
    -------
    values : ndarray
        Sorted distinct values.
    counts : ndarray of int64
        Summed counts.

    Examples
    --------
    >>> import numpy as np
    >>> v, c = unique_counts(np.array([2.0, 1.0, 2.0]), np.array([1, 5, 3]))
    >>> v.tolist(), c.tolist()
    ([1.0, 2.0], [5, 4])
    """
    u, inverse = np.unique(v, return_inverse=True)
    return u, np.bincount(inverse, weights=c, minlength=len(u)).astype(np.int64)


class GroupChain:
    """Group sorted values by relative closeness, fed bucket by bucket.

    A group is a run of sorted values, each within ``CDOP_GROUP_RTOL`` of the one
    before; it is reported by its smallest value. The open group is carried across
    buckets, so the groups do not depend on where the buckets are cut.
    """

    def __init__(self) -> None:
        self.first: float | None = None  # smallest value of the open group
        self.last = 0.0
        self.count = 0

    def feed(self, v: NDArray[np.float64], c: NDArray[np.int64]) -> Block:
        """The groups that are complete once these values (above all before) are in."""
        if len(v) == 0:
            return EMPTY
        gap = np.empty(len(v), dtype=bool)
        gap[1:] = np.diff(v) > CDOP_GROUP_RTOL * v[1:]
        gap[0] = self.first is None or v[0] - self.last > CDOP_GROUP_RTOL * v[0]
        self.last = float(v[-1])
        starts = np.flatnonzero(gap)
        if len(starts) == 0:
            self.count += int(c.sum())
            return EMPTY
        sums = np.add.reduceat(c, starts)
        values, counts = v[starts[:-1]], sums[:-1]
        if self.first is not None:
            head = self.count + int(c[: starts[0]].sum())
            values = np.concatenate([[self.first], values])
            counts = np.concatenate([[head], counts])
        self.first, self.count = float(v[starts[-1]]), int(sums[-1])
        return values, counts.astype(np.int64)

    def close(self) -> Block:
        """The open group, if any."""
        if self.first is None:
            return EMPTY
        out = np.array([self.first]), np.array([self.count], dtype=np.int64)
        self.first = None
        return out

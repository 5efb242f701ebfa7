"""Chunked enumeration of thruster subsets, in bounded memory.

A sweep over every ``k``-subset of ``n`` thrusters is cut into :class:`SubsetChunk`
pieces: a rank range ``[start, stop)`` in lexicographic (or colexicographic) order. A
chunk is a few integers, so it is cheap to send to a Dask worker; its subsets are built
only where it is evaluated (:meth:`SubsetChunk.indices`), by unranking in the
combinatorial number system, vectorised. Memory is that of one chunk, whatever ``n``.

Orders
------
``"lex"``
    ``(0,1,2) < (0,1,3) < ... < (0,2,3) < ...``: the order of
    :func:`itertools.combinations` and of every table the project prints.
``"colex"``
    By largest member first: ``(0,1,2) < (0,1,3) < (0,2,3) < (1,2,3) < (0,1,4) ...``,
    which is the order of the subsets' bit masks as integers.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from math import comb

import numpy as np
from numpy.typing import NDArray

from thrustalloc.errors import OptionError

__all__ = [
    "DEFAULT_CHUNK",
    "MAX_SUBSETS",
    "SubsetChunk",
    "binomials",
    "bit_masks",
    "colex_rank",
    "iter_subset_chunks",
    "subset_block",
]

#: Subsets per chunk by default: ~20 MB of index arrays and temporaries for 9-subsets.
DEFAULT_CHUNK = 100_000

#: Largest number of subsets of one size a sweep enumerates (ranks stay in int64).
MAX_SUBSETS = 2**62


@lru_cache(maxsize=64)
def binomials(n: int, k: int) -> NDArray[np.int64]:
    """Binomial coefficients as a table: ``table[c, j] = C(c, j)``.

    Parameters
    ----------
    n, k : int
        Rows ``c in 0..n`` and columns ``j in 0..k``.

    Returns
    -------
    ndarray of int64, shape (n + 1, k + 1)
        Read-only, cached per ``(n, k)``; the colex rank of sorted members
        ``c_0 < ... < c_{k-1}`` is ``sum_i table[c_i, i + 1]``.

    Examples
    --------
    >>> int(binomials(16, 5)[16, 5])
    4368
    """
    table = np.array([[comb(c, j) for j in range(k + 1)] for c in range(n + 1)], dtype=np.int64)
    table.setflags(write=False)
    return table


def _check(n: int, size: int) -> int:
    if not 1 <= size <= n:
        raise OptionError(f"subset size {size}: must be between 1 and {n}")
    total = comb(n, size)
    if total >= MAX_SUBSETS:
        raise OptionError(f"{total} subsets of {size} of {n} thrusters are too many to enumerate")
    return total


def _colex_unrank(n: int, k: int, ranks: NDArray[np.int64]) -> NDArray[np.intp]:
    """Rows ``c_0 < ... < c_{k-1}`` with colex rank ``sum_i C(c_i, i+1)`` equal to ``ranks``."""
    table = binomials(n, k)
    r = ranks.astype(np.int64, copy=True)
    out = np.empty((r.size, k), dtype=np.intp)
    for i in range(k - 1, -1, -1):
        c = np.searchsorted(table[:, i + 1], r, side="right") - 1
        out[:, i] = c
        r -= table[c, i + 1]
    return out


def colex_rank(n: int, rows: NDArray[np.intp]) -> NDArray[np.int64]:
    """Colex rank of each row of sorted member indices (the inverse of colex unranking)."""
    rows = np.asarray(rows, dtype=np.intp)
    k = rows.shape[-1]
    table = binomials(n, k)
    return table[rows, np.arange(1, k + 1)].sum(axis=-1)


def subset_block(n: int, size: int, start: int, stop: int, order: str = "lex") -> NDArray[np.intp]:
    """The ``size``-subsets of ``range(n)`` with ranks ``start..stop-1``, shape (m, size).

    Parameters
    ----------
    n, size : int
        ``size``-subsets of ``n`` thrusters.
    start, stop : int
        Rank range in the chosen order (clipped to ``0..C(n, size)``).
    order : {"lex", "colex"}
        See the module docstring.
    """
    total = _check(n, size)
    start, stop = max(0, int(start)), min(total, int(stop))
    if stop <= start:
        return np.zeros((0, size), dtype=np.intp)
    if order == "colex":
        return _colex_unrank(n, size, np.arange(start, stop, dtype=np.int64))
    if order != "lex":
        raise OptionError(f"order {order!r}: expected 'lex' or 'colex'")
    parts: list[NDArray[np.intp]] = []
    _lex_parts(n, size, start, stop, (), 0, 0, parts)
    return np.concatenate(parts) if len(parts) > 1 else parts[0]


@lru_cache(maxsize=1024)
def _all_lex(m: int, t: int) -> NDArray[np.intp]:
    """Every ``t``-subset of ``range(m)`` in lex order (cached, read-only)."""
    if t == 0:
        out = np.zeros((1, 0), dtype=np.intp)
    elif t == m:
        out = np.arange(m, dtype=np.intp)[None, :]
    else:
        blocks = []
        for j in range(m - t + 1):
            tail = _all_lex(m - j - 1, t - 1)
            head = np.full((len(tail), 1), j, dtype=np.intp)
            blocks.append(np.hstack([head, tail + (j + 1)]))
        out = np.concatenate(blocks)
    out.setflags(write=False)
    return out


def _lex_parts(
    n: int,
    k: int,
    lo: int,
    hi: int,
    prefix: tuple[int, ...],
    first: int,
    base: int,
    out: list[NDArray[np.intp]],
) -> None:
    """Append the subsets with lex ranks in ``[lo, hi)`` that extend ``prefix``.

    The extensions of ``prefix`` (next member ``>= first``) have ranks from ``base``.
    """
    rem = k - len(prefix)
    count = comb(n - first, rem)
    if lo <= base and base + count <= hi:  # the whole block: prefix + every tail
        tail = _all_lex(n - first, rem) + first
        head = np.broadcast_to(np.asarray(prefix, dtype=np.intp), (len(tail), len(prefix)))
        out.append(np.hstack([head, tail]))
        return
    for j in range(first, n - rem + 1):
        child = comb(n - j - 1, rem - 1)
        if base + child > lo and base < hi:
            _lex_parts(n, k, lo, hi, (*prefix, j), j + 1, base, out)
        base += child
        if base >= hi:
            return


def bit_masks(subsets: NDArray[np.intp]) -> NDArray[np.uint64]:
    """Bit mask of each subset (bit ``i`` = thruster ``i``), for layouts of <= 64 thrusters."""
    subsets = np.asarray(subsets, dtype=np.uint64)
    return np.bitwise_or.reduce(np.left_shift(np.uint64(1), subsets), axis=-1)


@dataclass(frozen=True)
class SubsetChunk:
    """The ``size``-subsets of ``n`` thrusters with ranks ``start..stop-1`` in ``order``."""

    n: int
    size: int
    start: int
    stop: int
    order: str = "lex"

    def __len__(self) -> int:
        return self.stop - self.start

    def indices(self) -> NDArray[np.intp]:
        """Member indices, one subset per row, shape (len(self), size)."""
        return subset_block(self.n, self.size, self.start, self.stop, self.order)


def iter_subset_chunks(
    n: int, size: int, chunk: int = DEFAULT_CHUNK, order: str = "lex"
) -> Iterator[SubsetChunk]:
    """Cut the ``size``-subsets of ``n`` thrusters into chunks of at most ``chunk`` subsets.

    Raises
    ------
    OptionError
        For a size outside ``1..n``, or a chunk that is not a positive integer.
    """
    from thrustalloc.parallel import parse_positive_int

    chunk = parse_positive_int(chunk, "chunk size")
    total = _check(n, size)
    for start in range(0, total, chunk):
        yield SubsetChunk(n, size, start, min(total, start + chunk), order)

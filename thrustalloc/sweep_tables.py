"""The tables a subset sweep reads, from one chunked pass over the 5-column sets.

A sweep over the subsets of a layout that tests rank 6 and positive span needs two
tables built from the hyperplanes spanned by 5 columns of ``D``: the
:class:`~thrustalloc.spanning.HyperplaneTable` (which columns lie on each side of each
hyperplane) and the zero sets of :func:`~thrustalloc.full_rank.zero_sets` (the
columns on each hyperplane, from which the rank-deficient subsets are listed). Built
one after the other they are two passes of one SVD per 5-column set; here they come
from one pass, in chunks of :data:`~thrustalloc.facets.FACET_CHUNK` 5-column sets
(:func:`~thrustalloc.facets.facet_chunk`), which a :class:`~thrustalloc.parallel.ChunkRunner`
spreads over its workers. The results equal
:func:`~thrustalloc.spanning.hyperplane_table` and :func:`~thrustalloc.full_rank.zero_sets`
(the tests compare them): the same SVDs and tolerances, the 5-column sets in colex
order, which is the order of their bit masks.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import RANK_RTOL, column_norms_sq, layout_rank
from thrustalloc.facets import FACET_CHUNK, facet_chunk
from thrustalloc.full_rank import SweepContext, sweep_context
from thrustalloc.parallel import ChunkRunner
from thrustalloc.spanning import MAX_HYPERPLANES, SIDE_RTOL, HyperplaneTable
from thrustalloc.subsets import SubsetChunk, iter_subset_chunks

__all__ = ["TablePart", "sweep_tables", "table_part"]


@dataclass(frozen=True, eq=False)
class TablePart:
    """One chunk of the tables: rows of the hyperplane table, and zero sets found.

    Attributes
    ----------
    masks, positive, negative : ndarray of int64, shape (m,)
        Bit masks of each 5-column set, of the columns strictly on the normal's side
        and strictly on the other side.
    normals : ndarray, shape (m, 6)
        Unit normal of each hyperplane.
    spanning : ndarray of bool, shape (m,)
        The 5 columns have rank 5.
    zero : ndarray of uint64
        Sorted distinct bit masks of the columns on a hyperplane holding 6 or more.
    """

    masks: NDArray[np.int64]
    positive: NDArray[np.int64]
    negative: NDArray[np.int64]
    normals: NDArray[np.float64]
    spanning: NDArray[np.bool_]
    zero: NDArray[np.uint64]


def table_part(config: ThrusterConfig, chunk: SubsetChunk) -> TablePart:
    """Both tables' rows for one chunk of 5-column sets (colex order), from one SVD each.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (at most 62 thrusters).
    chunk : SubsetChunk
        5-subsets in colex order.

    Returns
    -------
    TablePart

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> from thrustalloc.subsets import SubsetChunk
    >>> part = table_part(load_config("paper16"), SubsetChunk(16, 5, 0, 10, "colex"))
    >>> part.masks.tolist()[:3]
    [31, 47, 55]
    """
    n = config.n
    fc = facet_chunk(config, chunk)
    spanning = fc.sv5 > RANK_RTOL * float(np.linalg.norm(config.D, 2))
    tol = SIDE_RTOL * float(np.sqrt(column_norms_sq(config).max()))
    bits = np.left_shift(np.int64(1), np.arange(n, dtype=np.int64))
    positive = (fc.side > tol).astype(np.int64) @ bits
    negative = (fc.side < -tol).astype(np.int64) @ bits
    on = np.abs(fc.side[spanning]) <= tol
    on = on[on.sum(axis=1) >= 6]
    ubits = bits.astype(np.uint64)
    zero = (
        np.unique(np.bitwise_or.reduce(np.where(on, ubits, np.uint64(0)), axis=1))
        if len(on)
        else np.zeros(0, dtype=np.uint64)
    )
    masks = bits[fc.cols].sum(axis=1) if len(fc.cols) else np.zeros(0, dtype=np.int64)
    return TablePart(masks, positive, negative, fc.normals, spanning, zero)


def sweep_tables(
    config: ThrusterConfig,
    sizes: list[int],
    runner: ChunkRunner,
    *,
    progress: bool | None = None,
    chunk: int = FACET_CHUNK,
) -> tuple[SweepContext | None, HyperplaneTable | None]:
    """The rank context of a sweep over these sizes, and the layout's hyperplane table.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sizes : list of int
        Subset sizes the sweep visits.
    runner : ChunkRunner
        Where the chunks of 5-column sets run.
    progress : bool, optional
        Progress bar (see :mod:`thrustalloc.parallel`).
    chunk : int
        5-column sets per chunk.

    Returns
    -------
    context : SweepContext or None
        :func:`~thrustalloc.full_rank.sweep_context` (None: the layout's rank is below 6).
    table : HyperplaneTable or None
        :func:`~thrustalloc.spanning.hyperplane_table`; None where that is too large
        (more than 62 thrusters or ``MAX_HYPERPLANES`` 5-column sets) or when the
        layout's rank is below 6.

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> from thrustalloc.parallel import ChunkRunner
    >>> with ChunkRunner() as runner:
    ...     ctx, table = sweep_tables(load_config("paper16"), [7], runner)
    >>> ctx.structural, len(table.masks)
    (True, 4368)
    """
    n = config.n
    if layout_rank(config) < 6:
        return None, None
    if n > 62 or comb(n, 5) > MAX_HYPERPLANES:
        return sweep_context(config, sizes), None
    parts: list[Any] = list(
        runner.imap(
            table_part,
            iter_subset_chunks(n, 5, chunk, order="colex"),
            context=config,
            total=comb(n, 5),
            weight=len,
            progress=progress,
            desc=f"facets of {n} thrusters",
            unit="facet",
        )
    )
    zero = np.unique(np.concatenate([p.zero for p in parts]))
    ctx = sweep_context(config, sizes, zero=zero)
    table = HyperplaneTable(
        np.concatenate([p.masks for p in parts]),
        np.concatenate([p.normals for p in parts]),
        np.concatenate([p.positive for p in parts]),
        np.concatenate([p.negative for p in parts]),
        np.concatenate([p.spanning for p in parts]),
    )
    return ctx, table

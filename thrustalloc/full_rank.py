"""Which subsets have rank 6, without an SVD per subset: the listed rank-deficient ones.

A layout of rank 6 has a subset of rank < 6 iff the subset lies in a hyperplane spanned
by 5 columns of ``D``, so the rank-deficient subsets are exactly the subsets of the
*zero sets* of the facet table (the columns on each such hyperplane,
:func:`zero_sets`), listed once per size (:func:`deficient_subsets`). Generic layouts
have none of 6 or more thrusters; symmetric ones have a few thousand. A sweep over
subsets in chunks reads them from one :class:`SweepContext` (:func:`sweep_context`),
sent once to each worker, and tests a chunk with :func:`reaches_rank`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import RANK_RTOL, column_norms_sq, layout_rank, subset_rank
from thrustalloc.facets import facet_chunk
from thrustalloc.spanning import SIDE_RTOL, HyperplaneTable
from thrustalloc.subsets import bit_masks, iter_subset_chunks

__all__ = [
    "MAX_DEFICIENT",
    "SweepContext",
    "deficient_subsets",
    "reaches_rank",
    "sweep_context",
    "zero_sets",
]

#: Largest number of rank-deficient subsets of one size listed from the zero sets; above
#: it (very degenerate layouts) the rank is tested per subset by SVD instead.
MAX_DEFICIENT = 2_000_000


def zero_sets(config: ThrusterConfig, chunk: int = 20_000) -> NDArray[np.uint64] | None:
    """Bit masks of the columns on each hyperplane spanned by 5 columns (>= 6 of them).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    chunk : int
        5-column sets per batched SVD.

    Returns
    -------
    ndarray of uint64 or None
        Sorted distinct masks (bit ``i`` = thruster ``i``); None when the layout has
        more than 64 thrusters (masks do not fit).

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> len(zero_sets(load_config("paper16"))) > 0  # paper16 is symmetric
    True
    """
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

    Each lies in the zero set of some facet hyperplane.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (rank 6).
    size : int
        Subset size, at least 6.
    zero_sets : ndarray of uint64
        From :func:`zero_sets`.

    Returns
    -------
    ndarray of uint64 or None
        None when there would be more than :data:`MAX_DEFICIENT` (test per subset then).
    """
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


@dataclass(frozen=True, eq=False)
class SweepContext:
    """Read-only inputs of a sweep's chunk function, sent once to each worker.

    Attributes
    ----------
    config : ThrusterConfig
        The layout.
    sq : ndarray, shape (n,)
        :func:`~thrustalloc.diagnostics.column_norms_sq` (CDOP is ``sqrt(sq[s].sum())``).
    rank : int
        Rank a subset must reach to count.
    controllable : bool
        Count only positively spanning subsets.
    structural : bool
        Rank from the listed rank-deficient subsets (else by SVD per subset).
    deficient : dict of int to ndarray of uint64
        :func:`deficient_subsets` per size (when ``structural``).
    table : HyperplaneTable, optional
        For the positive-span test.
    """

    config: ThrusterConfig
    sq: NDArray[np.float64]
    rank: int
    controllable: bool
    structural: bool
    deficient: dict[int, NDArray[np.uint64]] = field(default_factory=dict)
    table: HyperplaneTable | None = None


def reaches_rank(ctx: SweepContext, size: int, s: NDArray[np.intp]) -> NDArray[np.bool_]:
    """Which subsets (rows) reach the context's rank: listed deficient ones out, or by SVD.

    Parameters
    ----------
    ctx : SweepContext
        From :func:`sweep_context` with ``size`` among its sizes.
    size : int
        Subset size (the width of ``s``).
    s : ndarray of int, shape (k, size)
        One subset per row.

    Returns
    -------
    ndarray of bool, shape (k,)
    """
    if not ctx.structural:
        return subset_rank(ctx.config, s) >= ctx.rank
    keep = np.ones(len(s), dtype=bool)
    deficient = ctx.deficient.get(size)
    if deficient is not None and len(deficient):
        masks = bit_masks(s)
        j = np.minimum(np.searchsorted(deficient, masks), len(deficient) - 1)
        keep = deficient[j] != masks
    return keep


def sweep_context(
    config: ThrusterConfig,
    sizes: list[int],
    *,
    rank: int = 6,
    controllable: bool = False,
    table: HyperplaneTable | None = None,
    zero: NDArray[np.uint64] | None = None,
) -> SweepContext | None:
    """The chunk context of a sweep over subsets of these sizes.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sizes : list of int
        Subset sizes the sweep visits.
    rank : int
        Rank a subset must reach (6: listed from the zero sets when there are few).
    controllable : bool
        Recorded for the chunk function (count positively spanning subsets only).
    table : HyperplaneTable, optional
        Recorded for the positive-span test.
    zero : ndarray of uint64, optional
        :func:`zero_sets` of the layout when already computed (one pass less).

    Returns
    -------
    SweepContext or None
        None when the layout's own rank is below ``rank`` (no subset reaches it).

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc import load_config
    >>> ctx = sweep_context(load_config("paper16"), [6])
    >>> bool(reaches_rank(ctx, 6, np.array([[0, 1, 2, 3, 4, 5]]))[0])
    False
    """
    n = config.n
    if layout_rank(config) < rank:
        return None
    structural = rank == 6 and n <= 64
    deficient: dict[int, NDArray[np.uint64]] = {}
    if structural:
        zero = zero_sets(config) if zero is None else zero
        for k in sizes:
            d = None if zero is None else deficient_subsets(config, k, zero)
            if d is None:
                structural = False
                break
            deficient[k] = d
    return SweepContext(
        config=config,
        sq=column_norms_sq(config),
        rank=rank,
        controllable=controllable,
        structural=structural,
        deficient=deficient if structural else {},
        table=table,
    )

"""Searches over thruster subsets: CDOP groups and the subset of smallest CDOP.

:func:`cdop_groups` lists every distinct CDOP value among the full-rank subsets of each
size, with counts (the paper's Table 2); :func:`controllable_cdop_groups` does so for the
subsets that positively span R^6. :func:`smallest_cdop_subset` and
:func:`smallest_cdop_controllable_subset` find the subset of one size with the smallest
CDOP. All of them visit the subsets in chunks, in bounded memory.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import BATCH, CDOP_GROUP_RTOL, subset_cdop, subset_rank
from thrustalloc.errors import ConfigError
from thrustalloc.full_rank import reaches_rank, sweep_context
from thrustalloc.spanning import hyperplane_table_or_none, subset_positive_span
from thrustalloc.subsets import subset_block
from thrustalloc.sweeps import CdopGroup, iter_cdop_groups

__all__ = [
    "CdopGroup",
    "cdop_groups",
    "controllable_cdop_groups",
    "smallest_cdop_controllable_subset",
    "smallest_cdop_subset",
]


def cdop_groups(
    config: ThrusterConfig, sizes: Iterable[int], *, rank: int = 6, **kwargs: Any
) -> list[CdopGroup]:
    """Distinct CDOP values among the full-rank subsets of each size, with counts.

    The subsets are enumerated in chunks (``thrustalloc.sweeps.iter_cdop_groups``,
    which also streams the groups); ``kwargs`` (``chunk``, ``scheduler``, ``progress``)
    are passed on to it.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sizes : iterable of int
        Subset sizes to enumerate (every subset of each size is evaluated).
    rank : int, default 6
        Rank a subset's D must reach to be counted.

    Returns
    -------
    list of CdopGroup
        Sorted by size, then CDOP. Sizes with no full-rank subset contribute nothing.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> groups = ta.cdop_groups(config, [6])
    >>> [(g.size, round(g.cdop, 4), g.subsets) for g in groups][:1]
    [(6, 2.5456, 256)]
    """
    return list(iter_cdop_groups(config, sizes, rank=rank, **kwargs))


def smallest_cdop_subset(config: ThrusterConfig, size: int, *, rank: int = 6) -> NDArray[np.intp]:
    """The full-rank subset of ``size`` thrusters with the smallest CDOP.

    Ties (equal CDOP to within ``CDOP_GROUP_RTOL``) are broken by taking the
    lexicographically first subset of thruster indices.

    Raises
    ------
    ConfigError
        If no subset of that size reaches the rank.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> ta.smallest_cdop_subset(config, 6).tolist()
    [0, 1, 2, 8, 9, 10]
    """
    keep = _rank_test(config, size, rank)
    return _smallest_cdop(config, size, keep, f"has rank {rank}")


def _rank_test(
    config: ThrusterConfig, size: int, rank: int
) -> Callable[[NDArray[np.intp]], NDArray[np.bool_]]:
    """A batch test ``rank(D_S) >= rank``.

    From the listed rank-deficient subsets when ``rank`` is 6 (:mod:`thrustalloc.full_rank`),
    else by SVD.
    """
    if not 1 <= size <= config.n:
        raise ConfigError(f"subset size {size}: must be between 1 and {config.n}")
    if rank == 6 and size >= 6:
        ctx = sweep_context(config, [size])
        if ctx is None:
            return lambda s: np.zeros(len(s), dtype=bool)
        return lambda s: reaches_rank(ctx, size, s)
    return lambda s: subset_rank(config, s) >= rank


def _smallest_cdop(
    config: ThrusterConfig,
    size: int,
    keep: Callable[[NDArray[np.intp]], NDArray[np.bool_]],
    what: str,
) -> NDArray[np.intp]:
    """The subset of ``size`` thrusters kept by ``keep`` with the smallest CDOP.

    ``keep`` maps a batch of subsets (rows of indices) to a boolean mask. Ties within
    ``CDOP_GROUP_RTOL`` go to the lexicographically first subset.
    """
    if not 1 <= size <= config.n:
        raise ConfigError(f"subset size {size}: must be between 1 and {config.n}")
    best: tuple[float, NDArray[np.intp]] | None = None
    for start in range(0, comb(config.n, size), BATCH):
        s = subset_block(config.n, size, start, start + BATCH)
        ok = keep(s)
        if not ok.any():
            continue
        values = subset_cdop(config, s)[ok]
        # first subset (lexicographic) within the tie tolerance of the batch minimum
        i = int(np.flatnonzero(values <= values.min() * (1 + CDOP_GROUP_RTOL))[0])
        if best is None or values[i] < best[0] * (1 - CDOP_GROUP_RTOL):
            best = (float(values[i]), s[ok][i])
    if best is None:
        raise ConfigError(f"no subset of {size} thrusters {what}")
    return best[1].copy()


def controllable_cdop_groups(
    config: ThrusterConfig, sizes: Iterable[int], **kwargs: Any
) -> list[CdopGroup]:
    """Distinct CDOP values among the subsets of each size that positively span R^6.

    Like :func:`cdop_groups`, counting only the subsets whose thrusters, push-only,
    give every wrench near zero (``subset_positive_span``;
    it takes at least 7). The subsets are enumerated in chunks
    (``thrustalloc.sweeps.iter_cdop_groups`` with ``controllable=True``, which also
    streams the groups).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sizes : iterable of int
        Subset sizes to enumerate, each in ``1..n`` (sizes below 7 contribute nothing).
    **kwargs
        ``chunk``, ``scheduler``, ``progress``, ``spill``, ``tmpdir`` of
        ``thrustalloc.sweeps.iter_cdop_blocks``.

    Returns
    -------
    list of CdopGroup
        Sorted by size, then CDOP; ``subsets`` counts the positively spanning subsets
        of the group. Empty when no subset of these sizes positively spans.

    Raises
    ------
    OptionError
        For a size outside ``1..n`` or a bad chunk, spill or scheduler (before any work).

    Examples
    --------
    paper16 controls all six degrees of freedom with 8 of its thrusters, in 4 ways:

    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> groups = ta.controllable_cdop_groups(config, [7, 8])
    >>> [(g.size, round(g.cdop, 4), g.subsets) for g in groups]
    [(8, 2.9665, 4)]
    """
    return list(iter_cdop_groups(config, sizes, controllable=True, **kwargs))


def smallest_cdop_controllable_subset(config: ThrusterConfig, size: int) -> NDArray[np.intp]:
    """The positively spanning subset of ``size`` thrusters with the smallest CDOP.

    Ties (equal CDOP within ``CDOP_GROUP_RTOL``) go to the lexicographically first set.

    Raises
    ------
    ConfigError
        If no subset of that size positively spans R^6 (none of fewer than 7 can).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> ta.smallest_cdop_controllable_subset(config, 12).tolist()
    [0, 1, 2, 4, 5, 6, 8, 9, 10, 11, 12, 13]
    """
    table = hyperplane_table_or_none(config)
    full = _rank_test(config, size, 6)

    def keep(s: NDArray[np.intp]) -> NDArray[np.bool_]:
        return subset_positive_span(config, s, table=table, rank_ok=full(s))

    return _smallest_cdop(config, size, keep, "positively spans R^6 (push-only 6-DOF control)")

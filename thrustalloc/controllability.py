"""The controllability table: rank, CDOP and positive span of many subsets at once."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import iter_subsets, subset_cdop, subset_rank
from thrustalloc.errors import ConfigError
from thrustalloc.spanning import hyperplane_table_or_none, subset_positive_span

__all__ = ["ControllabilityTable", "controllability_table"]


@dataclass(frozen=True, eq=False)
class ControllabilityTable:
    """Rank, CDOP and positive span of many subsets (one row each).

    Attributes
    ----------
    masks : ndarray of int64, shape (k,)
        Bit mask of each subset (bit i = thruster i).
    size, rank : ndarray of int, shape (k,)
    cdop : ndarray, shape (k,)
    positive_span : ndarray of bool, shape (k,)
    """

    masks: NDArray[np.int64]
    size: NDArray[np.intp]
    rank: NDArray[np.intp]
    cdop: NDArray[np.float64]
    positive_span: NDArray[np.bool_]

    def members(self, row: int) -> NDArray[np.intp]:
        """Thruster indices of subset ``row``."""
        m = int(self.masks[row])
        return np.array([i for i in range(m.bit_length()) if m >> i & 1], dtype=np.intp)


def controllability_table(
    config: ThrusterConfig, sizes: Iterable[int] | None = None
) -> ControllabilityTable:
    """Rank, CDOP and positive span of every subset of the given sizes (default: all).

    Subsets are listed by size, then lexicographically.
    """
    sizes = range(1, config.n + 1) if sizes is None else sorted(set(sizes))
    table = hyperplane_table_or_none(config)
    bits = np.left_shift(np.int64(1), np.arange(config.n, dtype=np.int64))
    masks, size_col, ranks, cdops, spans = [], [], [], [], []
    for size in sizes:
        for s in iter_subsets(config.n, size):
            masks.append(bits[s].sum(axis=1))
            size_col.append(np.full(len(s), size, dtype=np.intp))
            ranks.append(subset_rank(config, s))
            cdops.append(subset_cdop(config, s))
            spans.append(subset_positive_span(config, s, table=table))
    if not masks:
        raise ConfigError("controllability_table: no subset sizes given")
    return ControllabilityTable(
        masks=np.concatenate(masks),
        size=np.concatenate(size_col),
        rank=np.concatenate(ranks),
        cdop=np.concatenate(cdops),
        positive_span=np.concatenate(spans),
    )

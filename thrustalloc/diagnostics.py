"""CDOP and the other per-subset measures of a thruster layout.

Everything here is vectorised over subsets: a subset is a row of a boolean mask or
of an index array, and a batch of subsets is evaluated with a few array operations.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError

__all__ = [
    "RANK_RTOL",
    "CdopGroup",
    "cdop",
    "cdop_groups",
    "column_norms_sq",
    "iter_subsets",
    "pinv_amplification",
    "smallest_cdop_subset",
    "subset_cdop",
    "subset_rank",
]

#: Singular values of D below ``RANK_RTOL * sigma_max`` count as zero in rank tests.
RANK_RTOL = 1e-9

#: CDOP values closer than this (relative) are reported as one value in tables.
CDOP_GROUP_RTOL = 1e-9

#: Subsets evaluated per batch (bounds the memory of the vectorised rank test).
BATCH = 20_000


def column_norms_sq(config: ThrusterConfig) -> NDArray[np.float64]:
    """Squared norm ``||h_i||^2`` of every column of D, shape (n,)."""
    return np.einsum("ij,ij->j", config.D, config.D)


def cdop(config: ThrusterConfig, active: Iterable[int | str] | None = None) -> float:
    r"""Configuration dilution of precision of a set of thrusters (Yue & Duan 2011).

    .. math::

        \mathrm{CDOP} = \sqrt{\operatorname{tr}(D_S D_S^T)}
                      = \sqrt{\textstyle\sum_{i \in S} \lVert h_i \rVert^2},
        \qquad h_i = [(d_i - c) \times e_i;\ e_i]

    For independent thrust errors of variance :math:`\sigma^2` on the thrusters of
    ``S``, the RMS norm of the resulting wrench error is :math:`\sigma\,\mathrm{CDOP}`.
    It mixes N·m and N, so it depends on the length unit and on the centre of mass
    ``c``; it is invariant under rotations of the body frame.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    active : iterable of int or str, optional
        The thrusters taking part (indices or names). Default: all of them.

    Returns
    -------
    float
        CDOP, in the layout's mixed units (N·m and N per N). 0.0 for an empty set.
    """
    sq = column_norms_sq(config)
    if active is None:
        return float(np.sqrt(sq.sum()))
    idx = config.index(active) if not isinstance(active, np.ndarray) else active
    return float(np.sqrt(sq[np.asarray(idx, dtype=np.intp)].sum()))


def pinv_amplification(config: ThrusterConfig, active: Iterable[int | str] | None = None) -> float:
    """Frobenius norm of ``pinv(D_S)``: RMS thrust error per unit RMS wrench-demand error.

    This is the GNSS-style dilution of precision in the other direction: from an error
    in the demanded wrench to the error in the pseudo-inverse thrusts. It shrinks as
    thrusters are added, where CDOP grows.
    """
    D = config.D if active is None else config.D[:, config.index(active)]
    return float(np.linalg.norm(np.linalg.pinv(D), "fro"))


def iter_subsets(n: int, size: int, batch: int = BATCH) -> Iterator[NDArray[np.intp]]:
    """Yield all ``size``-subsets of ``range(n)`` in lexicographic order, in batches.

    Each batch is an integer array of shape (k, size).
    """
    if not 1 <= size <= n:
        raise ConfigError(f"subset size {size}: must be between 1 and {n}")
    it = combinations(range(n), size)
    total = comb(n, size)
    done = 0
    while done < total:
        k = min(batch, total - done)
        flat = np.fromiter((i for c in _take(it, k) for i in c), dtype=np.intp, count=k * size)
        done += k
        yield flat.reshape(k, size)


def _take(it: Iterator[tuple[int, ...]], k: int) -> Iterator[tuple[int, ...]]:
    for _ in range(k):
        yield next(it)


def subset_cdop(config: ThrusterConfig, subsets: NDArray[np.intp]) -> NDArray[np.float64]:
    """CDOP of each subset (rows of an index array), shape (k,)."""
    return np.sqrt(column_norms_sq(config)[subsets].sum(axis=1))


def subset_rank(config: ThrusterConfig, subsets: NDArray[np.intp]) -> NDArray[np.intp]:
    """Rank of ``D_S`` for each subset (rows of an index array), shape (k,).

    Computed from the singular values of the stacked ``(k, 6, size)`` matrices in one
    batched SVD; singular values below ``RANK_RTOL * sigma_max(D)`` count as zero.
    """
    stack = np.moveaxis(config.D[:, subsets], 1, 0)  # (k, 6, size)
    sv = np.linalg.svd(stack, compute_uv=False)
    scale = np.linalg.norm(config.D, 2)
    return np.count_nonzero(sv > RANK_RTOL * scale, axis=1)


@dataclass(frozen=True)
class CdopGroup:
    """Full-rank subsets of one size that share one CDOP value (a column of Table 2)."""

    size: int
    cdop: float
    subsets: int


def _group(values: NDArray[np.float64], size: int) -> list[CdopGroup]:
    if values.size == 0:
        return []
    v = np.sort(values)
    breaks = np.flatnonzero(np.diff(v) > CDOP_GROUP_RTOL * v[1:]) + 1
    starts = np.concatenate([[0], breaks])
    counts = np.diff(np.concatenate([starts, [v.size]]))
    return [CdopGroup(size, float(v[s]), int(c)) for s, c in zip(starts, counts)]


def cdop_groups(config: ThrusterConfig, sizes: Iterable[int], *, rank: int = 6) -> list[CdopGroup]:
    """Distinct CDOP values among the full-rank subsets of each size, with counts.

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
    """
    out: list[CdopGroup] = []
    for size in sorted(set(sizes)):
        kept = [
            subset_cdop(config, s)[subset_rank(config, s) >= rank]
            for s in iter_subsets(config.n, size)
        ]
        out.extend(_group(np.concatenate(kept), size))
    return out


def smallest_cdop_subset(config: ThrusterConfig, size: int, *, rank: int = 6) -> NDArray[np.intp]:
    """The full-rank subset of ``size`` thrusters with the smallest CDOP.

    Ties (equal CDOP to within ``CDOP_GROUP_RTOL``) are broken by taking the
    lexicographically first subset of thruster indices.

    Raises
    ------
    ConfigError
        If no subset of that size reaches the rank.
    """
    best: tuple[float, NDArray[np.intp]] | None = None
    for s in iter_subsets(config.n, size):
        ok = subset_rank(config, s) >= rank
        if not ok.any():
            continue
        values = subset_cdop(config, s)[ok]
        # first subset (lexicographic) within the tie tolerance of the batch minimum
        i = int(np.flatnonzero(values <= values.min() * (1 + CDOP_GROUP_RTOL))[0])
        if best is None or values[i] < best[0] * (1 - CDOP_GROUP_RTOL):
            best = (float(values[i]), s[ok][i])
    if best is None:
        raise ConfigError(f"no subset of {size} thrusters has rank {rank}")
    return best[1].copy()

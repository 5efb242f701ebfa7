"""CDOP and the other per-subset measures of a thruster layout.

Everything here is vectorised over subsets: a subset is a row of an index array, and a
batch of subsets is evaluated with a few array operations. The positive-span test lives
in :mod:`thrustalloc.spanning`, the searches over subsets (CDOP groups, smallest-CDOP
subsets) in :mod:`thrustalloc.subset_search` and the table of every subset in
:mod:`thrustalloc.controllability`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import MAX_ARM, ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.numeric import number

__all__ = [
    "BATCH",
    "CDOP_GROUP_RTOL",
    "RANK_RTOL",
    "cdop",
    "characteristic_length",
    "column_norms_sq",
    "iter_subsets",
    "layout_rank",
    "pinv_amplification",
    "resolve_length",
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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> round(ta.cdop(config), 4), round(ta.cdop(config, [0, 1, 2, 3, 4, 5]), 4)
    (4.1952, 2.5456)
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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> round(ta.pinv_amplification(config), 4)
    3.1125
    """
    D = config.D if active is None else config.D[:, config.index(active)]
    return float(np.linalg.norm(np.linalg.pinv(D), "fro"))


def characteristic_length(config: ThrusterConfig) -> float:
    r"""RMS torque arm of the layout, m: :math:`L = \sqrt{\tfrac1n \sum_i \lVert a_i \rVert^2}`.

    The default length that turns torques into forces (``T / L``) wherever a torque and
    a force are compared in one norm (allocation errors, the inscribed wrench ball).
    With it, a typical thruster's torque and force columns weigh alike. Falls back to
    1 m when every thrust line passes through the centre of mass.
    """
    arm = float(np.sqrt(np.mean(np.einsum("ij,ij->j", config.A, config.A))))
    return arm if arm > 0 else 1.0


def resolve_length(config: ThrusterConfig, length: float | None) -> float:
    """``length`` checked to be a positive number of metres, or the layout's default.

    Raises
    ------
    OptionError
        For a length that is not a finite number in [1e-6, 1e6] m (``MAX_ARM``).
    """
    if length is None:
        return characteristic_length(config)
    value = number(length, "length (m)", OptionError)
    if not 1 / MAX_ARM <= value <= MAX_ARM:  # T / L and its square stay in float64
        raise OptionError(
            f"length: {value:g} m is outside [{1 / MAX_ARM:g}, {MAX_ARM:g}] m (MAX_ARM); "
            "give the length in m"
        )
    if value <= 0:
        raise OptionError(f"length: must be a positive number of metres, found {length!r}")
    return value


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


def layout_rank(config: ThrusterConfig) -> int:
    """Rank of the layout's ``D`` (all thrusters), by the test of :func:`subset_rank`.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.

    Returns
    -------
    int
        0 to 6.

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> layout_rank(load_config("paper16"))
    6
    """
    return int(subset_rank(config, np.arange(config.n)[None, :])[0])

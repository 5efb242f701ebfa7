"""CDOP and the other per-subset measures of a thruster layout.

Everything here is vectorised over subsets: a subset is a row of a boolean mask or
of an index array, and a batch of subsets is evaluated with a few array operations.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from itertools import combinations
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.subsets import _binomials

__all__ = [
    "RANK_RTOL",
    "SIDE_RTOL",
    "CdopGroup",
    "ControllabilityTable",
    "HyperplaneTable",
    "cdop",
    "cdop_groups",
    "characteristic_length",
    "column_norms_sq",
    "controllability_table",
    "controllable_cdop_groups",
    "hyperplane_table",
    "iter_subsets",
    "pinv_amplification",
    "positive_null_vector",
    "positive_span",
    "positive_span_lp",
    "resolve_length",
    "smallest_cdop_controllable_subset",
    "smallest_cdop_subset",
    "subset_cdop",
    "subset_positive_span",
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
        For a length that is not a positive finite number.
    """
    if length is None:
        return characteristic_length(config)
    value = float(length)
    if not np.isfinite(value) or value <= 0:
        raise OptionError(f"length: must be a positive number of metres, found {length!r}")
    return value


def positive_null_vector(
    D: NDArray[np.float64], backend: str = "highs"
) -> NDArray[np.float64] | None:
    """A vector ``v`` with ``D v = 0`` and every ``v_i > 0`` (scaled to ``max v = 1``), or None.

    Found by the LP ``min sum(v) s.t. D v = 0, v >= 1`` on a backend of
    :mod:`thrustalloc.solvers` (any feasible point would do; the least-sum one keeps the
    components balanced). Such a vector exists exactly when the columns of ``D`` are
    positively dependent with every column taking part.
    """
    from thrustalloc.solvers import LP, SolverStatus, get_backend

    n = D.shape[1]
    lp = LP(np.ones(n), A_eq=D, b_eq=np.zeros(D.shape[0]), lb=np.ones(n))
    sol = get_backend(backend).prepare(lp).solve()
    if sol.status is not SolverStatus.OPTIMAL:
        return None
    v = sol.x
    scale = float(np.abs(D).max()) * float(np.abs(v).max())
    if np.abs(D @ v).max() > 1e-9 * max(scale, 1.0) or v.min() <= 0:
        return None
    return v / v.max()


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


def cdop_groups(
    config: ThrusterConfig, sizes: Iterable[int], *, rank: int = 6, **kwargs: Any
) -> list[CdopGroup]:
    """Distinct CDOP values among the full-rank subsets of each size, with counts.

    The subsets are enumerated in chunks (:func:`thrustalloc.sweeps.iter_cdop_groups`,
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
    """
    from thrustalloc.sweeps import iter_cdop_groups

    return list(iter_cdop_groups(config, sizes, rank=rank, **kwargs))


def smallest_cdop_subset(config: ThrusterConfig, size: int, *, rank: int = 6) -> NDArray[np.intp]:
    """The full-rank subset of ``size`` thrusters with the smallest CDOP.

    Ties (equal CDOP to within ``CDOP_GROUP_RTOL``) are broken by taking the
    lexicographically first subset of thruster indices.

    Raises
    ------
    ConfigError
        If no subset of that size reaches the rank.
    """
    keep = _rank_test(config, size, rank)
    return _smallest_cdop(config, size, keep, f"has rank {rank}")


def _rank_test(
    config: ThrusterConfig, size: int, rank: int
) -> Callable[[NDArray[np.intp]], NDArray[np.bool_]]:
    """A batch test ``rank(D_S) >= rank``.

    From the listed rank-deficient subsets when ``rank`` is 6 (:mod:`thrustalloc.sweeps`),
    else by SVD.
    """
    from thrustalloc.sweeps import _keep_rank6, _rank6_context

    if not 1 <= size <= config.n:
        raise ConfigError(f"subset size {size}: must be between 1 and {config.n}")
    if rank == 6 and size >= 6:
        ctx = _rank6_context(config, [size])
        if ctx is None:
            return lambda s: np.zeros(len(s), dtype=bool)
        return lambda s: _keep_rank6(ctx, size, s)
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
    from thrustalloc.subsets import subset_block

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


# --------------------------------------------------------------------------- positive span
#: ``|u . h_j| <= SIDE_RTOL * max_j ||h_j||`` puts column j on a hyperplane with unit normal u.
SIDE_RTOL = 1e-9

#: Largest number of 5-column hyperplanes the exact positive-span test tabulates; larger
#: layouts are tested with one linear programme per subset instead.
MAX_HYPERPLANES = 2_000_000


@dataclass(frozen=True, eq=False)
class HyperplaneTable:
    """Every hyperplane through 0 spanned by 5 columns of D, and which side each column is on.

    Attributes
    ----------
    masks : ndarray of int64, shape (m,)
        Bit mask (bit i = thruster i) of the 5 columns spanning each hyperplane, sorted.
    normals : ndarray, shape (m, 6)
        Unit normal of each hyperplane.
    positive, negative : ndarray of int64, shape (m,)
        Bit masks of the columns strictly on the normal's side and on the opposite side.
    spanning : ndarray of bool, shape (m,)
        True when the 5 columns have rank 5 (the hyperplane is defined by them).
    """

    masks: NDArray[np.int64]
    normals: NDArray[np.float64]
    positive: NDArray[np.int64]
    negative: NDArray[np.int64]
    spanning: NDArray[np.bool_]


def hyperplane_table(config: ThrusterConfig) -> HyperplaneTable:
    """Tabulate the hyperplanes spanned by every 5 columns of D (one batched SVD).

    Raises
    ------
    ConfigError
        If the layout has more than 62 thrusters or more than ``MAX_HYPERPLANES``
        5-subsets (use :func:`positive_span_lp` then).
    """
    n = config.n
    if n > 62 or comb(n, 5) > MAX_HYPERPLANES:
        raise ConfigError(
            f"{n} thrusters: {comb(n, 5)} hyperplanes are too many to tabulate; "
            "use positive_span_lp"
        )
    D = config.D
    if n < 5:
        empty = np.zeros(0, dtype=np.int64)
        return HyperplaneTable(empty, np.zeros((0, 6)), empty, empty, np.zeros(0, dtype=bool))
    five = np.array(list(combinations(range(n), 5)), dtype=np.intp)
    u, sv, _ = np.linalg.svd(np.moveaxis(D[:, five], 1, 0), full_matrices=True)
    spanning = sv[:, 4] > RANK_RTOL * np.linalg.norm(D, 2)
    normals = u[:, :, 5]
    side = normals @ D  # (m, n)
    tol = SIDE_RTOL * float(np.sqrt(column_norms_sq(config).max()))
    bits = np.left_shift(np.int64(1), np.arange(n, dtype=np.int64))
    positive = (side > tol).astype(np.int64) @ bits
    negative = (side < -tol).astype(np.int64) @ bits
    masks = bits[five].sum(axis=1)
    order = np.argsort(masks)
    return HyperplaneTable(
        masks[order], normals[order], positive[order], negative[order], spanning[order]
    )


def subset_positive_span(
    config: ThrusterConfig,
    subsets: NDArray[np.intp],
    *,
    table: HyperplaneTable | None = None,
    rank_ok: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    r"""Whether the columns of each subset positively span :math:`\mathbb{R}^6`.

    Push-only thrusters give every wrench near zero iff their columns' conic hull is
    :math:`\mathbb{R}^6` (Servidia & Pena 2005); rank 6 is necessary, not sufficient.

    The test is exact and needs no optimisation. For columns of rank 6 the cone they
    generate is not :math:`\mathbb{R}^6` iff its dual cone
    :math:`\{u : u^T h_j \ge 0\ \forall j\}` is not ``{0}``; that cone is pointed, so it
    then has an extreme ray, orthogonal to 5 linearly independent columns of the
    subset. Hence a rank-6 subset positively spans iff no hyperplane spanned by 5 of its
    columns has all its columns on one closed side. The hyperplanes of all 5-subsets of
    the layout are tabulated once (:func:`hyperplane_table`); each subset is then a few
    bit-mask operations per 5-subset it contains.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    subsets : ndarray of int, shape (k, size)
        One subset per row (thruster indices).
    table : HyperplaneTable, optional
        Reuse a table from :func:`hyperplane_table` across calls.
    rank_ok : ndarray of bool, shape (k,), optional
        Which subsets are known to have rank 6 (skips the batched SVD).

    Returns
    -------
    ndarray of bool, shape (k,)
    """
    subsets = np.asarray(subsets, dtype=np.intp)
    if subsets.ndim != 2:
        raise ConfigError(f"subsets: expected shape (k, size), found {subsets.shape}")
    k, size = subsets.shape
    out = np.zeros(k, dtype=bool)
    if size < 7 or k == 0:  # R^6 needs at least 7 vectors to span positively
        return out
    if table is None:
        table = _table_or_none(config)
    if table is None:
        return np.array([positive_span_lp(config, s) for s in subsets], dtype=bool)
    subsets = np.sort(subsets, axis=1)  # colex ranks need ascending members
    full = subset_rank(config, subsets) == 6 if rank_ok is None else np.asarray(rank_ok, bool)
    bits = np.left_shift(np.int64(1), np.arange(config.n, dtype=np.int64))
    # non-spanning 5-subsets never block: give them both sides full
    pos = np.where(table.spanning, table.positive, -1)
    neg = np.where(table.spanning, table.negative, -1)
    binom = _binomials(config.n, 5)[:, 1:]  # binom[c, i] = C(c, i + 1)
    local = np.array(list(combinations(range(size), 5)), dtype=np.intp)  # (c, 5)
    step = max(1, 1_000_000 // len(local))
    rows = np.flatnonzero(full)
    for start in range(0, len(rows), step):
        r = rows[start : start + step]
        s = subsets[r]
        smask = bits[s].sum(axis=1)[:, None]  # (b, 1)
        # the table lists every 5-subset in colex order: its row is the colex rank
        g = binom[s]  # (b, size, 5)
        j = g[:, local[:, 0], 0]
        for i in range(1, 5):
            j += g[:, local[:, i], i]
        one_side = ((smask & pos[j]) == 0) | ((smask & neg[j]) == 0)
        out[r] = ~one_side.any(axis=1)
    return out & full


def positive_span_lp(config: ThrusterConfig, active: Iterable[int | str] | None = None) -> bool:
    """Positive-span test by linear programming: rank 6 and ``D_S x = 0`` with ``x >= 1``.

    An independent check of :func:`subset_positive_span` (a strictly positive vector in
    the null space exists iff the columns' conic hull is the range of ``D_S``). Solved
    with the HiGHS backend of :mod:`thrustalloc.solvers`.
    """
    idx = np.arange(config.n) if active is None else np.asarray(config.index(active))
    if idx.size < 7 or subset_rank(config, idx[None, :])[0] < 6:
        return False
    return positive_null_vector(config.D[:, idx]) is not None


def positive_span(config: ThrusterConfig, active: Iterable[int | str] | None = None) -> bool:
    """Whether the given thrusters' columns positively span R^6 (6-DOF push-only control).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    active : iterable of int or str, optional
        The thrusters (indices or names). Default: all of them.

    See Also
    --------
    subset_positive_span : the exact test used, vectorised over subsets.
    """
    idx = np.arange(config.n) if active is None else np.asarray(config.index(active))
    return bool(subset_positive_span(config, idx[None, :])[0])


def _table_or_none(config: ThrusterConfig) -> HyperplaneTable | None:
    if config.n > 62 or comb(config.n, 5) > MAX_HYPERPLANES:
        return None
    return hyperplane_table(config)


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
    table = _table_or_none(config)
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


def controllable_cdop_groups(
    config: ThrusterConfig, sizes: Iterable[int], **kwargs: Any
) -> list[CdopGroup]:
    """Like :func:`cdop_groups`, counting only subsets that positively span R^6."""
    from thrustalloc.sweeps import iter_cdop_groups

    return list(iter_cdop_groups(config, sizes, controllable=True, **kwargs))


def smallest_cdop_controllable_subset(config: ThrusterConfig, size: int) -> NDArray[np.intp]:
    """The positively spanning subset of ``size`` thrusters with the smallest CDOP.

    Ties (equal CDOP within ``CDOP_GROUP_RTOL``) go to the lexicographically first set.

    Raises
    ------
    ConfigError
        If no subset of that size positively spans R^6 (none of fewer than 7 can).
    """
    table = _table_or_none(config)
    full = _rank_test(config, size, 6)

    def keep(s: NDArray[np.intp]) -> NDArray[np.bool_]:
        return subset_positive_span(config, s, table=table, rank_ok=full(s))

    return _smallest_cdop(config, size, keep, "positively spans R^6 (push-only 6-DOF control)")

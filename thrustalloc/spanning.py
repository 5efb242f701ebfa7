"""Positive span: whether push-only thrusters control all six degrees of freedom.

A set of thrusters gives every wrench near zero iff the conic hull of its columns of
``D`` is R^6 (:func:`subset_positive_span`, exact, from a table of the hyperplanes
spanned by 5 columns: :func:`hyperplane_table`), checked independently by linear
programming (:func:`positive_span_lp`, from :func:`positive_null_vector`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from itertools import combinations
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import RANK_RTOL, column_norms_sq, subset_rank
from thrustalloc.errors import ConfigError
from thrustalloc.subsets import binomials

__all__ = [
    "MAX_HYPERPLANES",
    "SIDE_RTOL",
    "HyperplaneTable",
    "hyperplane_table",
    "hyperplane_table_or_none",
    "positive_null_vector",
    "positive_span",
    "positive_span_lp",
    "subset_positive_span",
]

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
    bit-mask operations per 5-subset it contains, compiled by numba and stopping at the
    first one-sided hyperplane (:mod:`thrustalloc._span_kernel`; numpy without numba).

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
        table = hyperplane_table_or_none(config)
    if table is None:
        return np.array([positive_span_lp(config, s) for s in subsets], dtype=bool)
    if not (subsets[:, 1:] > subsets[:, :-1]).all():  # colex ranks need ascending members
        subsets = np.sort(subsets, axis=1)
    full = subset_rank(config, subsets) == 6 if rank_ok is None else np.asarray(rank_ok, bool)
    bits = np.left_shift(np.int64(1), np.arange(config.n, dtype=np.int64))
    # non-spanning 5-subsets never block: give them both sides full
    pos = np.where(table.spanning, table.positive, -1)
    neg = np.where(table.spanning, table.negative, -1)
    binom = binomials(config.n, 5)[:, 1:]  # binom[c, i] = C(c, i + 1)
    kernel = _compiled()
    if kernel is not None:  # the same test, compiled: stops at the first one-sided facet
        rows = np.flatnonzero(full)
        found = np.zeros(len(rows), dtype=bool)
        s = np.ascontiguousarray(subsets[rows], dtype=np.int64)
        kernel(s, np.ascontiguousarray(pos), np.ascontiguousarray(neg),
               np.ascontiguousarray(binom), bits, found)  # fmt: skip
        out[rows] = found
        return out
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


def _compiled() -> Any:
    """The compiled loop of :func:`subset_positive_span`, or None without numba."""
    try:
        from thrustalloc._span_kernel import positively_spanning
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    return positively_spanning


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

    Notes
    -----
    The test is ``subset_positive_span``'s, exact, vectorised over subsets.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> ta.positive_span(config), ta.positive_span(config, range(6))
    (True, False)
    """
    idx = np.arange(config.n) if active is None else np.asarray(config.index(active))
    return bool(subset_positive_span(config, idx[None, :])[0])


def hyperplane_table_or_none(config: ThrusterConfig) -> HyperplaneTable | None:
    """The layout's :func:`hyperplane_table`, or None where it would be too large.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.

    Returns
    -------
    HyperplaneTable or None
        None for more than 62 thrusters or more than ``MAX_HYPERPLANES`` 5-subsets
        (test by :func:`positive_span_lp` then).

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> len(hyperplane_table_or_none(load_config("paper16")).masks)
    4368
    """
    if config.n > 62 or comb(config.n, 5) > MAX_HYPERPLANES:
        return None
    return hyperplane_table(config)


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

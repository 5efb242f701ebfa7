"""CDOP groups with sampled members, for the Table 2 study, without holding every subset.

:func:`~thrustalloc.execution_errors.subset_study` simulates a few subsets of each CDOP
group. It needs, per size, each group's value, its number of rank-6 subsets, how many
of them positively span R^6, and the members at a few positions of the group's order
(by CDOP, then lexicographically). Those come from three streamed passes over the
subsets, in chunks (:mod:`thrustalloc.subsets`), on :mod:`thrustalloc.parallel`:

1. each chunk's distinct CDOP values with their counts of rank-6 and of positively
   spanning subsets (memory: the distinct values, a handful per group for the
   symmetric layouts such a study is run on);
2. for the values the sampled positions fall on, how many subsets each chunk holds;
3. the members at the sampled positions, from the chunks that hold them.

The positions are drawn exactly as the all-in-memory version drew them, so the study's
answers do not change.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import CDOP_GROUP_RTOL
from thrustalloc.full_rank import SweepContext, reaches_rank, sweep_context
from thrustalloc.parallel import ChunkRunner
from thrustalloc.spanning import hyperplane_table_or_none, subset_positive_span
from thrustalloc.subsets import DEFAULT_CHUNK, SubsetChunk, iter_subset_chunks

__all__ = ["SampledGroup", "sampled_groups"]


@dataclass(frozen=True, eq=False)
class SampledGroup:
    """One CDOP group of one size, with the members drawn for simulation."""

    size: int
    cdop: float
    subsets: int
    controllable: int
    chosen: NDArray[np.intp]


def _pass_values(ctx: SweepContext, chunk: SubsetChunk) -> tuple[NDArray[np.float64], ...]:
    """Distinct values of a chunk's rank-6 subsets: counts and positively spanning counts."""
    s = chunk.indices()
    keep = reaches_rank(ctx, chunk.size, s)
    s = s[keep]
    values = np.sqrt(ctx.sq[s].sum(axis=1))
    spans = subset_positive_span(ctx.config, s, table=ctx.table, rank_ok=np.ones(len(s), bool))
    u, inverse = np.unique(values, return_inverse=True)
    counts = np.bincount(inverse, minlength=len(u))
    return u, counts, np.bincount(inverse, weights=spans, minlength=len(u)).astype(np.int64)


def _pass_counts(
    ctx: SweepContext, task: tuple[SubsetChunk, NDArray[np.float64]]
) -> NDArray[np.int64]:
    """How many rank-6 subsets of the chunk have each wanted value (sorted)."""
    chunk, wanted = task
    s = chunk.indices()
    s = s[reaches_rank(ctx, chunk.size, s)]
    values = np.sqrt(ctx.sq[s].sum(axis=1))
    j = np.minimum(np.searchsorted(wanted, values), len(wanted) - 1)
    hit = wanted[j] == values
    return np.bincount(j[hit], minlength=len(wanted)).astype(np.int64)


def _pass_members(
    ctx: SweepContext, task: tuple[SubsetChunk, NDArray[np.float64], NDArray[np.int64]]
) -> NDArray[np.intp]:
    """Members with value ``values[i]`` at offset ``offsets[i]`` among the chunk's ones."""
    chunk, values_wanted, offsets = task
    s = chunk.indices()
    s = s[reaches_rank(ctx, chunk.size, s)]
    values = np.sqrt(ctx.sq[s].sum(axis=1))
    out = np.empty((len(offsets), chunk.size), dtype=np.intp)
    for i, (v, o) in enumerate(zip(values_wanted.tolist(), offsets.tolist(), strict=True)):
        out[i] = s[np.flatnonzero(values == v)[o]]
    return out


def _merge(parts: list[tuple[NDArray[Any], ...]]) -> tuple[NDArray[Any], ...]:
    if not parts:
        return np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64)
    v = np.concatenate([p[0] for p in parts])
    u, inverse = np.unique(v, return_inverse=True)
    c = np.bincount(inverse, weights=np.concatenate([p[1] for p in parts]), minlength=len(u))
    ps = np.bincount(inverse, weights=np.concatenate([p[2] for p in parts]), minlength=len(u))
    return u, c.astype(np.int64), ps.astype(np.int64)


def sampled_groups(
    config: ThrusterConfig,
    sizes: Sequence[int],
    per_group: int,
    chooser: np.random.Generator,
    *,
    chunk: int = DEFAULT_CHUNK,
    scheduler: Any = None,
    progress: bool | None = None,
) -> list[SampledGroup]:
    """The rank-6 CDOP groups of each size, with up to ``per_group`` members drawn.

    Groups come by size, then CDOP. For each, ``chooser.choice(subsets, take,
    replace=False)`` positions are drawn in that order (``take = min(per_group,
    subsets)``), sorted, and the members at those positions of the group's order (CDOP,
    then lexicographic) are returned.
    """
    sizes = sorted({int(k) for k in sizes})
    ctx = sweep_context(config, sizes, table=hyperplane_table_or_none(config))
    groups: list[tuple[int, float, int, int, NDArray[np.float64], NDArray[np.int64]]] = []
    with ChunkRunner(scheduler) as runner:
        for k in sizes:
            if k < 6 or ctx is None:
                continue
            chunks = list(iter_subset_chunks(config.n, k, chunk))
            parts = runner.map(
                _pass_values,
                chunks,
                context=ctx,
                weight=len,
                total=sum(len(c) for c in chunks),
                progress=progress,
                desc=f"{k}-subsets of {config.n}",
                unit="subset",
            )
            v, c, ps = _merge(parts)
            if len(v) == 0:
                continue
            breaks = np.flatnonzero(np.diff(v) > CDOP_GROUP_RTOL * v[1:]) + 1
            bounds = np.concatenate([[0], breaks, [len(v)]])
            for a, b in pairwise(bounds.tolist()):
                groups.append(
                    (k, float(v[a]), int(c[a:b].sum()), int(ps[a:b].sum()), v[a:b], c[a:b])
                )
        # positions drawn in group order, exactly as before
        draws = []
        for _, _, total, _, _, _ in groups:
            take = min(int(per_group), total)
            draws.append(np.sort(chooser.choice(total, take, replace=False)))
        chosen: list[NDArray[np.intp] | None] = [None] * len(groups)
        for k in sizes:
            chosen_k = _members(runner, ctx, config, k, groups, draws, chunk)
            for g, members in chosen_k.items():
                chosen[g] = members
    return [
        SampledGroup(
            k,
            value,
            total,
            ctrl,
            chosen[g] if chosen[g] is not None else np.zeros((0, k), np.intp),
        )
        for g, (k, value, total, ctrl, _, _) in enumerate(groups)
    ]


def _members(
    runner: ChunkRunner,
    ctx: SweepContext | None,
    config: ThrusterConfig,
    k: int,
    groups: list[Any],
    draws: list[NDArray[np.int64]],
    chunk: int,
) -> dict[int, NDArray[np.intp]]:
    """The members at the drawn positions of every group of size ``k``."""
    mine = [g for g, grp in enumerate(groups) if grp[0] == k]
    if not mine or ctx is None:
        return {}
    # each drawn position -> (exact value, offset among the subsets with that value)
    want_v, want_o, owner = [], [], []
    for g in mine:
        _, _, _, _, values, counts = groups[g]
        ends = np.cumsum(counts)
        e = np.searchsorted(ends, draws[g], side="right")
        starts = ends - counts
        want_v.append(values[e])
        want_o.append(draws[g] - starts[e])
        owner.append(np.full(len(e), g))
    wv, wo, own = np.concatenate(want_v), np.concatenate(want_o), np.concatenate(owner)
    wanted = np.unique(wv)
    chunks = list(iter_subset_chunks(config.n, k, chunk))
    per_chunk = np.array(runner.map(_pass_counts, [(c, wanted) for c in chunks], context=ctx))
    before = np.cumsum(per_chunk, axis=0) - per_chunk  # (chunks, wanted)
    col = np.searchsorted(wanted, wv)
    # the chunk holding each wanted (value, offset), and the offset inside it
    where = np.array(
        [np.searchsorted(before[:, j], o, side="right") - 1 for j, o in zip(col, wo, strict=True)],
        dtype=int,
    )
    local = wo - before[where, col]
    tasks, index = [], []
    for ci in np.unique(where):
        rows = np.flatnonzero(where == ci)
        tasks.append((chunks[ci], wv[rows], local[rows]))
        index.append(rows)
    found = runner.map(_pass_members, tasks, context=ctx)
    members = np.empty((len(wv), k), dtype=np.intp)
    for rows, m in zip(index, found, strict=True):
        members[rows] = m
    out: dict[int, NDArray[np.intp]] = {}
    for g in mine:
        out[g] = members[own == g]
    return out

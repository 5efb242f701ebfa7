"""Streamed CDOP groups against the all-in-memory enumeration they replace."""

from math import comb

import numpy as np
import pytest
from conftest import random_layout
from test_facets import structured_layout

import thrustalloc as ta
from thrustalloc.diagnostics import iter_subsets, subset_cdop, subset_rank
from thrustalloc.full_rank import deficient_subsets, zero_sets
from thrustalloc.spanning import hyperplane_table_or_none, subset_positive_span
from thrustalloc.sweeps import CdopGroup, iter_cdop_groups


def _group(values, size):
    """Group sorted values all at once (the grouping before streaming)."""
    if values.size == 0:
        return []
    v = np.sort(values)
    breaks = np.flatnonzero(np.diff(v) > 1e-9 * v[1:]) + 1
    starts = np.concatenate([[0], breaks])
    counts = np.diff(np.concatenate([starts, [v.size]]))
    return [CdopGroup(size, float(v[s]), int(c)) for s, c in zip(starts, counts)]


def reference_groups(cfg, sizes, controllable=False):
    """The grouping as done before streaming: every subset's CDOP held and sorted at once."""
    table = hyperplane_table_or_none(cfg)
    out = []
    for size in sizes:
        kept = [
            subset_cdop(cfg, s)[
                subset_positive_span(cfg, s, table=table)
                if controllable
                else subset_rank(cfg, s) >= 6
            ]
            for s in iter_subsets(cfg.n, size)
        ]
        out.extend(_group(np.concatenate(kept), size))
    return out


TABLE2 = [
    (7, 2.7423, 512), (7, 2.7641, 1536), (7, 2.7857, 1536), (7, 2.8071, 512),
    (8, 2.9257, 384), (8, 2.9462, 1920), (8, 2.9665, 3072), (8, 2.9866, 1920),
    (8, 3.0067, 384), (9, 3.0984, 128), (9, 3.1177, 1216), (9, 3.1369, 3136),
    (9, 3.1559, 3136), (9, 3.1749, 1216), (9, 3.1937, 128),
]  # fmt: skip


def test_readme_table2_counts_with_small_chunks_and_spills(paper16):
    groups = list(iter_cdop_groups(paper16, [7, 8, 9], chunk=333, spill=7))
    assert [(g.size, round(g.cdop, 4), g.subsets) for g in groups] == TABLE2


def test_every_size_of_paper16_matches_the_in_memory_grouping(paper16):
    sizes = range(1, 17)
    assert ta.cdop_groups(paper16, sizes) == reference_groups(paper16, sizes)
    assert list(iter_cdop_groups(paper16, sizes, chunk=1000, spill=3)) == reference_groups(
        paper16, sizes
    )


def test_controllable_groups_of_paper16_match(paper16):
    sizes = [7, 8, 9, 12]
    got = list(iter_cdop_groups(paper16, sizes, controllable=True, chunk=500, spill=4))
    assert got == reference_groups(paper16, sizes, controllable=True)
    assert {g.size for g in got} == {8, 9, 12}  # no 7-subset of paper16 spans R^6


@pytest.mark.parametrize("seed", [0, 1])
def test_random_and_structured_layouts_match(seed):
    rng = np.random.default_rng(seed)
    for cfg in (random_layout(rng, 12), structured_layout(rng, 13), structured_layout(rng, 11)):
        sizes = range(1, cfg.n + 1)
        ref = reference_groups(cfg, sizes)
        assert list(iter_cdop_groups(cfg, sizes, chunk=97, spill=50)) == ref
        ctrl = reference_groups(cfg, sizes, controllable=True)
        assert list(iter_cdop_groups(cfg, sizes, controllable=True, chunk=211)) == ctrl


def test_structured_layouts_do_have_rank_deficient_subsets_of_six_or_more():
    rng = np.random.default_rng(0)
    cfg = structured_layout(rng, 13)
    zero = zero_sets(cfg)
    found = deficient_subsets(cfg, 7, zero)
    brute = sum(int((subset_rank(cfg, s) < 6).sum()) for s in iter_subsets(cfg.n, 7))
    assert len(found) == brute > 0


def test_the_sum_of_counts_is_the_number_of_full_rank_subsets():
    cfg = random_layout(np.random.default_rng(5), 14)
    groups = list(iter_cdop_groups(cfg, [8], spill=100))
    assert sum(g.subsets for g in groups) == comb(14, 8)  # generic: every 8-subset rank 6
    values = [g.cdop for g in groups]
    assert values == sorted(values)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"sizes": [0]}, "between 1 and"),
        ({"sizes": [17]}, "between 1 and 16"),
        ({"sizes": []}, "no subset sizes"),
        ({"sizes": [7], "chunk": 0}, "positive integer"),
        ({"sizes": [7], "chunk": 2.5}, "positive integer"),
        ({"sizes": [7], "scheduler": "nowhere"}, "scheduler"),
    ],
)
def test_bad_arguments_fail_before_any_work(paper16, kwargs, fragment):
    with pytest.raises(ta.OptionError, match=fragment):
        iter_cdop_groups(paper16, **kwargs)


def reference_sampled(cfg, sizes, per_group, seed):
    """Groups and drawn members as the study drew them with every subset in memory."""
    chooser = np.random.default_rng(seed)
    out = []
    for k in sizes:
        subs = np.concatenate([s[subset_rank(cfg, s) == 6] for s in iter_subsets(cfg.n, k)])
        if len(subs) == 0:
            continue
        v = subset_cdop(cfg, subs)
        spans = subset_positive_span(cfg, subs)
        order = np.argsort(v, kind="stable")
        subs, v, spans = subs[order], v[order], spans[order]
        breaks = np.flatnonzero(np.diff(v) > 1e-9 * v[1:]) + 1
        for i, g in zip(np.concatenate([[0], breaks]), np.split(v, breaks)):
            out.append((k, float(g[0]), subs[i : i + len(g)], spans[i : i + len(g)]))
    drawn = []
    for k, value, subs, spans in out:
        rows = np.sort(chooser.choice(len(subs), min(per_group, len(subs)), replace=False))
        drawn.append((k, value, len(subs), int(spans.sum()), subs[rows]))
    return drawn


@pytest.mark.parametrize("chunk", [53, 100_000])
def test_sampled_groups_draw_the_same_members_as_the_in_memory_study(paper16, chunk):
    from thrustalloc.study_groups import sampled_groups

    rng = np.random.default_rng(9)
    for cfg, sizes in ((paper16, [7, 9]), (structured_layout(rng, 12), [6, 8])):
        ref = reference_sampled(cfg, sizes, 7, 11)
        got = sampled_groups(cfg, sizes, 7, np.random.default_rng(11), chunk=chunk)
        assert len(got) == len(ref) > 0
        for g, (k, value, total, ctrl, members) in zip(got, ref):
            assert (g.size, g.cdop, g.subsets, g.controllable) == (k, value, total, ctrl)
            assert np.array_equal(g.chosen, members)


def test_smallest_subsets_match_a_brute_force_search():
    rng = np.random.default_rng(17)
    for cfg in (structured_layout(rng, 12), random_layout(rng, 10), ta.load_config("paper16")):
        for size in (6, 7, 8):
            rows = [s[subset_rank(cfg, s) == 6] for s in iter_subsets(cfg.n, size)]
            subs = np.concatenate(rows)
            if len(subs):
                v = subset_cdop(cfg, subs)
                best = subs[np.flatnonzero(v <= v.min() * (1 + 1e-9))[0]]
                assert np.array_equal(ta.smallest_cdop_subset(cfg, size), best)
            spans = subs[subset_positive_span(cfg, subs)] if len(subs) else subs
            if len(spans):
                v = subset_cdop(cfg, spans)
                best = spans[np.flatnonzero(v <= v.min() * (1 + 1e-9))[0]]
                assert np.array_equal(ta.smallest_cdop_controllable_subset(cfg, size), best)
            else:
                with pytest.raises(ta.ConfigError, match="no subset"):
                    ta.smallest_cdop_controllable_subset(cfg, size)

"""CDOP summaries per subset size against a brute-force enumeration that holds every subset."""

from fractions import Fraction
from itertools import combinations
from math import comb
from unittest import mock

import numpy as np
import pytest
from conftest import random_layout
from test_facets import structured_layout

import thrustalloc as ta
import thrustalloc.spanning as spanning
from thrustalloc.cdop_sizes import PERCENTILES, cdop_summary
from thrustalloc.diagnostics import column_norms_sq
from thrustalloc.full_rank import sweep_context, zero_sets
from thrustalloc.parallel import ChunkRunner
from thrustalloc.spanning import hyperplane_table, positive_span_lp, subset_positive_span
from thrustalloc.sweep_tables import sweep_tables


def brute(cfg, size, controllable=False, lp=False):
    """Every subset of one size: (members, CDOP, rank 6, positively spans).

    Rank by SVD (numpy's matrix_rank), CDOP as the Frobenius norm of D_S, positive span
    by linear programming (``lp``) or by the numpy loop of the exact test.
    """
    subsets = np.array(list(combinations(range(cfg.n), size)), dtype=np.intp)
    stack = np.moveaxis(cfg.D[:, subsets], 1, 0)
    full = np.linalg.matrix_rank(stack) == 6
    norms = np.linalg.norm(stack, axis=(1, 2))
    if lp:
        spans = [positive_span_lp(cfg, s) for s in subsets]
    else:
        with mock.patch.object(spanning, "_compiled", lambda: None):
            spans = subset_positive_span(cfg, subsets, table=hyperplane_table(cfg)).tolist()
    rows = [
        (tuple(s.tolist()), float(v), bool(f), bool(p))
        for s, v, f, p in zip(subsets, norms, full, spans, strict=True)
    ]
    counted = [r for r in rows if (r[3] if controllable else r[2])]
    return rows, counted


def exact_order(cfg, counted):
    """Counted subsets by exact CDOP^2 (rational sum of the float norms), then indices."""
    sq = [Fraction(x) for x in column_norms_sq(cfg).tolist()]
    return sorted(counted, key=lambda r: (sum(sq[i] for i in r[0]), r[0]))


def check_against_brute(cfg, size, summary, controllable=False, lp=False):
    rows, counted = brute(cfg, size, controllable, lp)
    assert summary.subsets == comb(cfg.n, size) == len(rows)
    assert summary.rank6 == sum(r[2] for r in rows)
    assert summary.spanning == sum(r[3] for r in rows)
    assert summary.count == len(counted)
    if not counted:
        assert summary.cdop_min is None and summary.best == ()
        return
    values = np.array([r[1] for r in counted])
    assert summary.cdop_min == pytest.approx(values.min(), rel=1e-12)
    assert summary.cdop_max == pytest.approx(values.max(), rel=1e-12)
    for p in PERCENTILES:
        exact = np.percentile(values, p, method="inverted_cdf")
        assert abs(summary.percentiles[p] - exact) <= summary.percentile_error + 1e-12
    order = exact_order(cfg, counted)
    k = len(summary.best)
    assert k == min(5, len(counted))
    assert [b.indices for b in summary.best] == [r[0] for r in order[:k]]
    assert [b.spanning for b in summary.best] == [r[3] for r in order[:k]]
    assert [b.names for b in summary.best] == [
        tuple(cfg.names[i] for i in r[0]) for r in order[:k]
    ]
    edges, counts = summary.histogram
    assert counts.sum() == len(counted)
    if edges[0] == edges[-1]:  # every subset has one CDOP (one subset, or equal norms)
        assert counts.tolist() == [len(counted)]
        assert values.max() - values.min() <= 1e-12 * values.max()
        return
    assert np.all(np.diff(edges) > 0)
    assert edges[0] <= values.min() * (1 + 1e-12) and edges[-1] >= values.max() * (1 - 1e-12)
    found, _ = np.histogram(np.clip(values, edges[0], edges[-1]), bins=edges)  # 1-ulp ends
    near = np.abs(values[:, None] - edges[None, 1:-1]) <= 1e-9 * values.max()
    assert np.abs(found - counts).sum() <= 2 * near.sum()  # only values on a bin edge differ


@pytest.mark.parametrize("controllable", [False, True])
def test_small_random_layout_matches_svd_and_lp(controllable):
    cfg = random_layout(np.random.default_rng(3), 10)
    sizes = [5, 6, 7, 8, 9, 10]
    for s in cdop_summary(cfg, sizes, controllable=controllable, chunk=37):
        check_against_brute(cfg, s.size, s, controllable, lp=True)


@pytest.mark.parametrize("seed", [0, 1])
def test_random_and_structured_layouts_match(seed):
    rng = np.random.default_rng(seed)
    for cfg in (random_layout(rng, 12), structured_layout(rng, 12), structured_layout(rng, 11)):
        for controllable in (False, True):
            found = cdop_summary(cfg, [6, 7, 8, 9], controllable=controllable, chunk=101)
            for s in found:
                check_against_brute(cfg, s.size, s, controllable)


def test_paper16_ties_are_listed_in_thruster_order_and_groups_are_cdop_groups(paper16):
    found = cdop_summary(paper16, [6, 7, 8, 9], best=7, chunk=1000)
    for s in found:
        assert s.groups == tuple(ta.cdop_groups(paper16, [s.size]))
        assert s.distinct_groups == len(s.groups)
        _, counted = brute(paper16, s.size)
        order = exact_order(paper16, counted)
        assert [b.indices for b in s.best] == [r[0] for r in order[:7]]
    # the paper's Table 2 values, as the summary reports them
    seven = found[1]
    assert [round(g.cdop, 4) for g in seven.groups] == [2.7423, 2.7641, 2.7857, 2.8071]


def test_grouped_table_only_up_to_max_groups(paper16):
    found = cdop_summary(paper16, [7, 8, 9], max_groups=5)
    assert [s.distinct_groups for s in found] == [4, 5, 6]
    assert [s.groups is not None for s in found] == [True, True, False]
    assert all(s.groups is None for s in cdop_summary(paper16, [7], max_groups=0))


def test_a_generic_layout_has_no_grouped_table():
    cfg = random_layout(np.random.default_rng(8), 14)
    (s,) = cdop_summary(cfg, [7], chunk=500)
    assert s.groups is None and s.distinct_groups == s.count == comb(14, 7)


def test_chunking_and_best_count_do_not_change_the_answer():
    cfg = structured_layout(np.random.default_rng(4), 13)
    a = cdop_summary(cfg, [7, 8], chunk=53, best=3)
    b = cdop_summary(cfg, [7, 8], chunk=100_000, best=3)
    for x, y in zip(a, b, strict=True):
        assert x.best == y.best and x.groups == y.groups
        assert (x.rank6, x.spanning, x.cdop_min, x.cdop_max) == (
            y.rank6, y.spanning, y.cdop_min, y.cdop_max,
        )  # fmt: skip
        np.testing.assert_array_equal(x.histogram[1], y.histogram[1])
        assert x.percentiles == y.percentiles
    assert all(s.best == () for s in cdop_summary(cfg, [7], best=0))


def test_a_layout_below_rank_six_has_nothing_to_count():
    cfg = ta.ThrusterConfig.from_matrices(
        A=np.zeros((3, 8)), B=np.tile(np.eye(3), (1, 3))[:, :8], f_max=1.0
    )
    found = cdop_summary(cfg, [3, 7])
    assert [(s.rank6, s.count, s.cdop_min) for s in found] == [(0, 0, None), (0, 0, None)]


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"best": -1}, "best"),
        ({"bins": 0}, "bins"),
        ({"max_groups": 1.5}, "max_groups"),
        ({"chunk": 0}, "chunk"),
        ({"scheduler": "lcoal"}, "scheduler"),
    ],
)
def test_bad_arguments_fail_before_any_work(paper16, kwargs, fragment):
    from thrustalloc.cdop_sizes import iter_cdop_summaries

    with pytest.raises(ta.OptionError, match=fragment):
        iter_cdop_summaries(paper16, [7], **kwargs)


# ------------------------------------------------------------ the parts it is built from
def test_compiled_span_test_equals_the_numpy_loop_and_the_lp(monkeypatch):
    rng = np.random.default_rng(11)
    for cfg in (random_layout(rng, 11), structured_layout(rng, 11), ta.load_config("paper16")):
        table = hyperplane_table(cfg)
        for size in (7, 8, 10):
            s = np.array(list(combinations(range(cfg.n), size)))
            compiled = subset_positive_span(cfg, s, table=table)
            with monkeypatch.context() as m:
                m.setattr(spanning, "_compiled", lambda: None)
                loop = subset_positive_span(cfg, s, table=table)
            np.testing.assert_array_equal(compiled, loop)
            pick = rng.choice(len(s), size=min(25, len(s)), replace=False)
            assert [positive_span_lp(cfg, s[i]) for i in pick] == compiled[pick].tolist()


def test_one_pass_tables_equal_the_two_they_replace():
    rng = np.random.default_rng(2)
    for cfg in (random_layout(rng, 13), structured_layout(rng, 12), ta.load_config("paper16")):
        with ChunkRunner() as runner:
            ctx, table = sweep_tables(cfg, [7, 8], runner, chunk=333)
        ref = hyperplane_table(cfg)
        for field in ("masks", "normals", "positive", "negative", "spanning"):
            np.testing.assert_array_equal(getattr(table, field), getattr(ref, field))
        old = sweep_context(cfg, [7, 8])
        assert ctx.structural == old.structural
        for k in (7, 8):
            np.testing.assert_array_equal(ctx.deficient[k], old.deficient[k])
        assert zero_sets(cfg) is not None


def test_on_the_cluster_the_summary_is_the_same(paper16):
    cfg = structured_layout(np.random.default_rng(6), 12)
    here = cdop_summary(cfg, [7, 8], chunk=90)
    with ChunkRunner("local:2") as runner:
        there = cdop_summary(cfg, [7, 8], chunk=90, scheduler=runner._client)
    assert [s.best for s in there] == [s.best for s in here]
    assert [s.groups for s in there] == [s.groups for s in here]
    assert [(s.rank6, s.spanning, s.percentiles) for s in there] == [
        (s.rank6, s.spanning, s.percentiles) for s in here
    ]

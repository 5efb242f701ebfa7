"""The facet-table pass against the per-layout computations it replaces."""

from itertools import combinations

import numpy as np
import pytest
from conftest import random_layout

import thrustalloc as ta
from thrustalloc.analysis import BALL_RTOL, support_function
from thrustalloc.diagnostics import subset_rank
from thrustalloc.facets import facet_sweep, shift_matrix
from thrustalloc.spanning import hyperplane_table, subset_positive_span


def reference_ball(cfg, L):
    """The inscribed ball as computed before the facet pass: a fresh table per layout."""
    if cfg.n < 6 or subset_rank(cfg, np.arange(cfg.n)[None, :])[0] < 6:
        return 0.0
    table = hyperplane_table(cfg)
    u = table.normals[table.spanning] * np.array([L] * 3 + [1.0] * 3)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    unscaled = u * np.array([1 / L] * 3 + [1.0] * 3)
    up, down = support_function(cfg, unscaled), support_function(cfg, -unscaled)
    depth = np.minimum(up, down)
    return float(depth.min()) if depth.min() > BALL_RTOL * float(np.max(up + down)) else 0.0


def reference_tolerance(cfg):
    """Positive span of every survivor set, each tested on its own."""
    out = {}
    for failed in (1, 2):
        for lost in combinations(range(cfg.n), failed):
            keep = np.array([i for i in range(cfg.n) if i not in lost])[None, :]
            out[lost] = bool(subset_positive_span(cfg, keep)[0])
    return out


def structured_layout(rng, n):
    """Axis-aligned thrusters on a coarse grid: many coplanar sets and tied facets."""
    axes = np.vstack([np.eye(3), -np.eye(3)])
    dirs = axes[rng.integers(0, 6, n)]
    pos = rng.integers(-2, 3, size=(n, 3)) * 0.5
    return ta.ThrusterConfig(
        names=tuple(f"S{i}" for i in range(n)), positions=pos, directions=dirs, f_max=0.5
    )


def layouts():
    rng = np.random.default_rng(20)
    yield random_layout(rng, 4)  # fewer than 5: no facet at all
    yield random_layout(rng, 6)
    yield random_layout(rng, 9)
    yield random_layout(rng, 11)
    yield structured_layout(rng, 12)
    yield structured_layout(rng, 10)
    yield ta.load_config("paper16")
    base = random_layout(rng, 10)
    fmin = np.where(np.arange(10) % 3 == 0, 0.1, 0.0)
    yield ta.ThrusterConfig(
        names=base.names,
        positions=base.positions,
        directions=base.directions,
        f_min=fmin,
        f_max=1.0,
    )


@pytest.mark.parametrize("cfg", list(layouts()), ids=lambda c: f"{c.names[0]}{c.n}")
def test_check_reuses_the_facet_table_and_agrees_with_per_layout_answers(cfg):
    L = 0.7
    report = ta.check_layout(cfg, length=L)
    assert report.ball.radius == pytest.approx(reference_ball(cfg, L), rel=1e-9, abs=1e-12)
    for i, name in enumerate(cfg.names):
        ref = reference_ball(cfg.without([i]), L)
        assert report.single_failure_ball_radius[name] == pytest.approx(ref, rel=1e-9, abs=1e-12)
    ref = reference_tolerance(cfg)
    names = cfg.names
    for (t,), ok in ((k, v) for k, v in ref.items() if len(k) == 1):
        assert (names[t] in report.failures.single_tolerated) == ok
        assert (names[t] in report.failures.single_not_tolerated) == (not ok)
    tolerated = set(report.failures.double_tolerated)
    not_tolerated = set(report.failures.double_not_tolerated)
    for (a, b), ok in ((k, v) for k, v in ref.items() if len(k) == 2):
        assert ((names[a], names[b]) in tolerated) == ok
        assert ((names[a], names[b]) in not_tolerated) == (not ok)
    assert report.positive_span == ta.positive_span(cfg)


def test_some_layouts_above_break_tolerance_so_the_comparison_means_something():
    kinds = set()
    for cfg in layouts():
        ft = ta.failure_tolerance(cfg)
        kinds.add((bool(ft.single_tolerated), bool(ft.single_not_tolerated)))
        kinds.add((bool(ft.double_tolerated), bool(ft.double_not_tolerated)))
    assert (True, True) in kinds


def test_shifted_facets_give_the_moved_layouts_ball():
    rng = np.random.default_rng(4)
    cfg = random_layout(rng, 10)
    shifts = [np.array([0.2, -0.1, 0.3]), np.array([0.0, 0.0, -0.4])]
    sweep = facet_sweep(cfg, length=0.5, shifts=shifts)
    for delta, ball in zip(shifts, sweep.shifted):
        moved = cfg.with_com(np.asarray(cfg.com) + delta)
        assert np.allclose(shift_matrix(delta) @ cfg.D, moved.D)
        assert ball.depth == pytest.approx(reference_ball(moved, 0.5), rel=1e-9)


def test_chunking_does_not_change_the_answers(paper16):
    a = facet_sweep(paper16, length=0.3, failures=True, spans=True, chunk=97)
    b = facet_sweep(paper16, length=0.3, failures=True, spans=True)
    assert a.ball.depth == b.ball.depth and a.ball.normal.tolist() == b.ball.normal.tolist()
    assert np.array_equal(a.failed_depth, b.failed_depth)
    assert np.array_equal(a.blocked2, b.blocked2)
    assert a.ball.facets == b.ball.facets


def test_large_layouts_take_the_lp_path_for_failures_and_it_agrees(paper16, monkeypatch):
    from thrustalloc.analysis import tolerance

    rng = np.random.default_rng(31)
    for cfg in (paper16, structured_layout(rng, 11)):
        by_facets = ta.failure_tolerance(cfg)
        monkeypatch.setattr(tolerance, "MAX_HYPERPLANES", 0)  # as for > 48 thrusters
        assert ta.failure_tolerance(cfg) == by_facets
        monkeypatch.undo()

"""Figures say what the numbers say: no bars for failed answers, hollow markers for
answers thrusters cannot execute, groups at their own CDOP, labels that do not collide."""

from __future__ import annotations

import numpy as np
import pytest

import thrustalloc as ta

plt = pytest.importorskip("matplotlib.pyplot")

from thrustalloc.plots import (  # noqa: E402
    plot_cdop_error,
    plot_execution_error,
    plot_layout,
    plot_thrusts,
)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def with_failures(paper16, table1):
    return ta.compare(paper16, table1, failed=["T1"], stuck={"T3": 0.02})


def _markers(ax):
    """Data markers (not error-bar caps, '_', nor the analytic crosses, 'x')."""
    skip = ("None", None, "", "_", "|", "x")
    return [ln for ln in ax.get_lines() if ln.get_marker() not in skip]


def _hollow(line) -> bool:
    return line.get_fillstyle() == "none" or line.get_markerfacecolor() in ("none", "white")


def test_failed_answers_draw_no_bars(with_failures, paper16):
    fig = plot_thrusts(with_failures)
    for ax, demand in zip(fig.axes, with_failures.demands.names):
        answered = [
            r
            for r in with_failures.by_demand(demand)
            if r.allocation is not None and r.status is not ta.Status.FAILED
        ]
        failed = [r for r in with_failures.by_demand(demand) if r.status is ta.Status.FAILED]
        assert failed and any(r.allocation is not None for r in failed)
        bars = [p for c in ax.containers for p in c.patches]
        assert len(bars) == paper16.n * len(answered)
        drawn = sorted(p.get_height() for p in bars)
        expected = sorted(float(f) for r in answered for f in r.thrusts)
        np.testing.assert_allclose(drawn, expected, atol=1e-15)
        assert "nullspace: failed (no bars)" in ax.get_title(loc="right")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "nullspace (failed: nothing drawn)" in labels
    assert fig.axes[0].get_ylabel() == "thrust (N)"


def test_failed_answers_are_not_points_in_the_cdop_figure(with_failures):
    fig = plot_cdop_error(with_failures)
    answered = [
        r
        for r in with_failures.records
        if r.allocation is not None and r.status is not ta.Status.FAILED
    ]
    for ax in fig.axes[:2]:
        assert len(_markers(ax)) == len(answered)


def test_montecarlo_markers_hollow_exactly_for_inexecutable_answers(paper16, table1):
    records = ta.monte_carlo(paper16, table1, samples=100)
    fig = plot_execution_error(records)
    ax = fig.axes[0]
    points = [
        (float(x), float(y), _hollow(ln))
        for ln in _markers(ax)
        for x, y in zip(ln.get_xdata(), ln.get_ydata())
    ]
    for r in records:
        match = [h for x, y, h in points if x == r.cdop and y == r.rms_error]
        assert match, r
        assert all(h == (r.status not in ("optimal", "saturated")) for h in match)
    assert any(r.status == "out_of_limits" for r in records)  # pinv: some hollow
    title = ax.get_title()
    assert all(name in title for name in ta.available_allocators())
    assert "σ = 0.001 N" in title


def test_subset_study_markers_at_group_cdop_and_hollow_when_out_of_limits(paper16, table1):
    records = ta.subset_study(paper16, table1, [7, 8, 9], samples=60, subsets_per_group=3)
    assert all(r.out_of_limits == r.sampled for r in records)  # pinv pulls on every subset
    fig = plot_execution_error(records)
    ax = fig.axes[0]
    lines = _markers(ax)
    xs = sorted(float(x) for ln in lines for x in ln.get_xdata())
    np.testing.assert_array_equal(xs, sorted(r.cdop for r in records))
    groups = {round(g.cdop, 9) for g in ta.cdop_groups(paper16, [7, 8, 9])}
    assert {round(x, 9) for x in xs} == groups  # the values thrustalloc cdop prints
    assert all(_hollow(ln) for ln in lines)
    crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    ys = sorted(float(y) for ln in crosses for y in ln.get_ydata())
    np.testing.assert_allclose(ys, sorted(r.predicted_rms for r in records))
    assert "pinv" in ax.get_title()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "hollow: not executable (out of limits / failed)" in labels
    assert "filled: executable" not in labels
    assert "(N·m and N" in ax.get_ylabel() and "CDOP" in ax.get_xlabel()


def _boxes(fig, ax, names):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return {
        t.get_text(): t.get_window_extent(renderer)
        for t in ax.texts
        if t.get_text().split(" (")[0] in names
    }


@pytest.mark.parametrize(
    "kwargs",
    [
        {"failed": ["T1"], "stuck": {"T3": 0.02}},
        {"active": [0, 2, 3, 8, 9, 11]},
        {"elev": 10.0, "azim": 30.0},
    ],
)
def test_layout_labels_do_not_overlap_and_stay_in_the_figure(paper16, kwargs):
    fig = plot_layout(paper16, **kwargs)
    ax = fig.axes[0]
    boxes = _boxes(fig, ax, paper16.names)
    assert len(boxes) == paper16.n
    items = list(boxes.items())
    for i, (a, ba) in enumerate(items):
        for b, bb in items[i + 1 :]:
            assert not ba.overlaps(bb), (a, b)
    fig_box = fig.bbox
    for name, box in boxes.items():
        assert fig_box.x0 <= box.x0 and box.x1 <= fig_box.x1, name
        assert fig_box.y0 <= box.y0 and box.y1 <= fig_box.y1, name
    if "stuck" in kwargs:
        assert "T3 (0.02 N)" in boxes


def test_save_figure_into_a_missing_folder_is_one_line(tmp_path, paper16):
    from thrustalloc.plots import save_figure

    with pytest.raises(ta.OptionError, match="cannot write the figure") as info:
        save_figure(plot_layout(paper16), tmp_path / "no" / "fig.png")
    assert "\n" not in str(info.value)

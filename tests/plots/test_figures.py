"""Figures: what they draw, how they are written, and the message without matplotlib."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import main

plt = pytest.importorskip("matplotlib.pyplot")

from thrustalloc.plots import (  # noqa: E402
    FIGURE_FORMATS,
    check_figure_path,
    plot_cdop_error,
    plot_layout,
    plot_thrusts,
    save_figure,
)
from thrustalloc.plots._mpl import PlotUnavailable, require_matplotlib  # noqa: E402

MAGIC = {".png": b"\x89PNG", ".svg": b"<?xml", ".pdf": b"%PDF"}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def result(paper16, table1) -> ta.Comparison:
    return ta.compare(paper16, table1)


def _bars(ax):
    return [p for c in ax.containers for p in c.patches]


def _out_of_limits(config, thrusts):
    slack = ta.LIMIT_RTOL * config.f_max
    return (thrusts < config.f_min - slack) | (thrusts > config.f_max + slack)


def test_thrusts_figure_draws_every_thrust(result, paper16, table1):
    fig = plot_thrusts(result)
    axes = fig.axes
    assert len(axes) == len(table1)
    for ax, demand in zip(axes, table1.names):
        assert ax.get_title(loc="left").startswith(f"{demand}: C = [")
        assert ax.get_ylabel() == "thrust (N)"
        recs = [r for r in result.by_demand(demand) if r.allocation is not None]
        bars = _bars(ax)
        assert len(bars) == paper16.n * len(recs)
        heights = sorted(b.get_height() for b in bars)
        expected = sorted(float(f) for r in recs for f in r.thrusts)
        np.testing.assert_allclose(heights, expected, atol=1e-15)
        hatched = [b for b in bars if b.get_hatch()]
        n_bad = sum(int(_out_of_limits(paper16, r.thrusts).sum()) for r in recs)
        assert len(hatched) == n_bad
        assert n_bad > 0  # pinv breaks the limits on every Table 1 demand
        for r in result.by_demand(demand):
            assert r.allocator in ax.get_title(loc="right")
    assert axes[-1].get_xlabel() == "thruster"
    assert [t.get_text() for t in axes[-1].get_xticklabels()] == list(paper16.names)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert set(result.allocators) <= set(labels) and "outside limits" in labels


def test_thrusts_figure_with_failures(paper16, table1):
    res = ta.compare(paper16, table1, allocators=["pinv"], failed=["T2"], stuck={"T5": 0.01})
    fig = plot_thrusts(res)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "failed off" in labels
    assert all("stuck" in [t.get_text() for t in ax.texts] for ax in fig.axes)


def test_cdop_error_figure(result):
    fig = plot_cdop_error(result)
    assert len(fig.axes) == 2
    answered = [r for r in result.records if r.allocation is not None]
    for ax, attr in zip(fig.axes, ("residual_torque", "residual_force")):
        assert ax.get_yscale() == "log"
        assert ax.get_xlabel() == "CDOP of the active thrusters"
        points = [line for line in ax.get_lines() if line.get_marker() not in ("None", None)]
        assert len(points) == len(answered)
        xs = sorted(float(line.get_xdata()[0]) for line in points)
        np.testing.assert_allclose(xs, sorted(r.cdop for r in answered))
        floor = min(float(line.get_ydata()[0]) for line in points)
        ys = sorted(float(line.get_ydata()[0]) for line in points)
        expected = sorted(max(getattr(r, attr), floor) for r in answered)
        np.testing.assert_allclose(ys, expected, rtol=1e-12)
        hollow = [line for line in points if line.get_markerfacecolor() == "none"]
        assert len(hollow) == sum(not r.valid for r in answered)
    assert "(N·m)" in fig.axes[0].get_ylabel() and "(N)" in fig.axes[1].get_ylabel()


def test_layout_figure(paper16):
    fig = plot_layout(paper16, failed=["T1"], stuck={"T3": 0.01}, active=[1, 3])
    ax = fig.axes[0]
    assert ax.name == "3d"
    texts = [t.get_text() for t in ax.texts]
    for name in paper16.names:
        assert any(t == name or t.startswith(name + " (") for t in texts)
    assert "T3 (0.01 N)" in texts
    assert ax.get_xlabel() == "x (m)" and ax.get_zlabel() == "z (m)"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"failed off", "stuck on", "active", "idle"} <= set(legend)


@pytest.mark.parametrize("ext", FIGURE_FORMATS)
def test_save_figure_by_extension(tmp_path, paper16, ext):
    path = save_figure(plot_layout(paper16), tmp_path / f"layout{ext}")
    assert path.read_bytes()[: len(MAGIC[ext])] == MAGIC[ext]


def test_unknown_extension(tmp_path):
    with pytest.raises(ta.OptionError, match=r"'\.jpg'; use one of \.png, \.svg, \.pdf"):
        check_figure_path(tmp_path / "x.jpg")
    with pytest.raises(ta.OptionError, match="'\\(none\\)'"):
        check_figure_path(tmp_path / "x")


def test_cli_plot_svg(capsys, tmp_path):
    target = tmp_path / "t.svg"
    assert main(["compare", "--allocators", "pinv", "--plot", str(target)]) == 0
    capsys.readouterr()
    assert target.read_bytes()[:5] == b"<?xml"


def test_message_without_matplotlib(monkeypatch, capsys, result, tmp_path):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(PlotUnavailable, match=r'pip install "thrustalloc\[plot\]"'):
        require_matplotlib()
    with pytest.raises(ImportError, match="matplotlib"):  # PlotUnavailable is an ImportError
        plot_thrusts(result)
    code = main(["compare", "--allocators", "pinv", "--plot", str(tmp_path / "t.png")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert "plotting needs matplotlib" in err and "Traceback" not in err

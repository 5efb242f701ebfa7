"""``simulate --plot``: thresholds with their values, the pulse mode, events, thruster lines."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from thrustalloc.cli import main
from thrustalloc.sim import Event, default_scenario, simulate

plt = pytest.importorskip("matplotlib.pyplot")
from matplotlib.colors import to_hex  # noqa: E402

from thrustalloc.sim.plots import plot_simulation, thruster_style  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def pulsed():
    sc = default_scenario(
        duration=20.0,
        pulses={"mode": "schmitt", "min_on_time": 0.02},
        events=(Event("stuck", "T3", 5.0, 1.5, 0.02), Event("off", "T9", 12.0, 0.5)),
        name="pulsed slew",
    )
    return simulate(sc, ["lp", "qp"])


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def _vertical(ax) -> list:
    return [ln for ln in ax.get_lines() if len(set(ln.get_xdata())) == 1 and ln.get_xdata()[0]]


def test_title_gives_the_pulse_mode_and_thresholds_their_values(pulsed):
    fig = plot_simulation(pulsed)
    ax_att, ax_pos = fig.axes[0], fig.axes[1]
    assert ax_att.get_title() == (
        "pulsed slew: errors to the target; pulsed: schmitt, min_on_time 0.02"
    )
    for ax, value, text in ((ax_att, 0.5, "threshold 0.5°"), (ax_pos, 0.05, "threshold 0.05 m")):
        (line,) = [ln for ln in ax.get_lines() if ln.get_label() == text]
        assert list(line.get_ydata()) == [value, value] and line.get_linestyle() == "--"
        assert text in _legend(ax)
    smooth = simulate(default_scenario(duration=2.0), ["lp"])
    title = plot_simulation(smooth).axes[0].get_title()
    assert title.endswith("errors to the target; continuous thrust")
    bare = plot_simulation(list(smooth))  # plain results: no scenario, no thresholds
    assert not [ln for ln in bare.axes[0].get_lines() if "threshold" in ln.get_label()]
    assert bare.axes[0].get_title().endswith("continuous thrust")


def test_failures_and_their_detection_are_marked_on_every_panel(pulsed):
    fig = plot_simulation(pulsed)
    expected = {(5.0, "-"), (6.5, ":"), (12.0, "-"), (12.5, ":")}
    for ax in fig.axes:
        marks = {(float(ln.get_xdata()[0]), ln.get_linestyle()) for ln in _vertical(ax)}
        assert marks == expected
        assert all(to_hex(ln.get_color()) == "#000000" for ln in _vertical(ax))
    legend = _legend(fig.axes[0])
    for text in (
        "T3 stuck at 0.02 N at 5 s",
        "T3 detected at 6.5 s",
        "T9 off at 12 s",
        "T9 detected at 12.5 s",
    ):
        assert text in legend


def test_sixteen_thruster_lines_differ_in_colour_or_style_and_show_the_record(pulsed):
    fig = plot_simulation(pulsed)
    names = pulsed.scenario.layout.names
    for ax, result in zip(fig.axes[2:], pulsed, strict=True):
        lines = [ln for ln in ax.get_lines() if ln.get_label() in names]
        assert [ln.get_label() for ln in lines] == list(names)
        pairs = {(to_hex(ln.get_color()), ln.get_linestyle()) for ln in lines}
        assert len(pairs) == 16
        for i, ln in enumerate(lines):
            np.testing.assert_array_equal(ln.get_ydata(), result.record.on_times[:, i] * 1e3)
        assert _legend(ax) == list(names)
        assert ax.get_ylabel() == "on-time (ms)"
    assert len({(to_hex(c), s) for c, s in map(thruster_style, range(40))}) == 40


def test_cli_plot_draws_the_scenario(tmp_path, monkeypatch):
    import thrustalloc.plots.allocations as figures

    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, _path: drawn.append(fig))
    path = tmp_path / "sc.toml"
    path.write_text(
        textwrap.dedent(
            """
            duration = 10.0
            allocators = ["lp"]
            [pulses]
            mode = "remainder"
            [settling]
            attitude_deg = 2.0
            [[events]]
            kind = "off"
            thruster = "T1"
            time = 4.0
            delay = 1.0
            """
        ),
        encoding="utf-8",
    )
    assert main(["simulate", str(path), "--plot", str(tmp_path / "fig.png")]) == 0
    (fig,) = drawn
    assert fig.axes[0].get_title().endswith("pulsed: remainder")
    assert "threshold 2°" in _legend(fig.axes[0])
    assert {float(ln.get_xdata()[0]) for ln in _vertical(fig.axes[2])} == {4.0, 5.0}

"""Figure 1 of Yue & Duan 2011: allocation error against CDOP under random execution error."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from thrustalloc.execution_errors import MonteCarloRecord, SubsetGroupRecord
from thrustalloc.plots._mpl import require_matplotlib

__all__ = ["plot_execution_error"]

_MARKERS = "osD^vP*Xhp<>"
#: Statuses of answers real thrusters can execute.
EXECUTABLE = ("optimal", "saturated")


def _model_text(error: str, sigma: float) -> str:
    if error == "additive":
        return f"additive thrust error on the active thrusters, σ = {sigma:.3g} N"
    if error == "proportional":
        return f"proportional thrust error, σ = {100 * sigma:.3g} % of each thrust"
    return f"thrust direction error of {np.degrees(sigma):.3g}° (random azimuth)"


def _executable_fraction(r: Any) -> float:
    """Share of the answers behind a marker that real thrusters can execute."""
    if isinstance(r, SubsetGroupRecord):
        return 1.0 - r.out_of_limits / r.sampled if r.sampled else 0.0
    return 1.0 if r.status in EXECUTABLE else 0.0


def plot_execution_error(
    records: Sequence[MonteCarloRecord] | Sequence[SubsetGroupRecord],
    *,
    ax: Any = None,
    title: str | None = None,
) -> Any:
    """Plot Monte Carlo RMS allocation error against CDOP.

    Parameters
    ----------
    records : sequence of MonteCarloRecord or SubsetGroupRecord
        From :func:`~thrustalloc.monte_carlo` (one colour per allocator, each marker at
        the CDOP of the thrusters the answer fires) or
        :func:`~thrustalloc.subset_study` (the pseudo-inverse ``pinv`` over
        sampled subsets; one colour per subset size, each marker at its group's CDOP,
        the value ``thrustalloc cdop`` lists).
    ax : matplotlib Axes, optional
        Draw into it; default: a new figure.
    title : str, optional
        Default: names the allocator(s) and the error model.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    Error bars are 2 standard errors. Filled markers are answers real thrusters can
    execute (``optimal`` or ``saturated``); hollow markers are answers they cannot
    (``out_of_limits`` or ``failed``), simulated as the paper does; in the subset study
    a half-filled marker is a group where only some sampled subsets' answers are
    executable. For the additive model the analytic line ``RMS |E| = sigma * CDOP`` is
    drawn; for the other models, whose prediction depends on the thrusts, and for the
    subset study (where the pseudo-inverse may leave a subset member at zero thrust, so
    fewer thrusters err than the group's CDOP counts), each analytic value is a black
    cross.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.plots import plot_execution_error, require_matplotlib
    >>> config = ta.load_config("paper16")
    >>> records = ta.monte_carlo(config, ta.load_demands("paper-table1"), ["pinv"],
    ...                          sigma=0.001, samples=200)
    >>> fig = plot_execution_error(records)
    >>> len(fig.axes) >= 1
    True
    >>> require_matplotlib().close(fig)
    """
    plt = require_matplotlib()
    from matplotlib.lines import Line2D

    if not records:
        raise ValueError("plot_execution_error: no records")
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.6, 4.9))
    else:
        fig = ax.figure
    first = records[0]
    subsets = isinstance(first, SubsetGroupRecord)
    key = (lambda r: f"{r.size} thrusters") if subsets else (lambda r: r.allocator)
    groups: dict[str, list[Any]] = {}
    for r in records:
        groups.setdefault(key(r), []).append(r)
    xs_all = []
    handles: list[Any] = []
    fills = set()
    for i, (label, rs) in enumerate(groups.items()):
        x = np.array([r.cdop for r in rs])
        y = np.array([r.rms_error for r in rs])
        se = np.array([r.rms_se for r in rs])
        share = np.array([_executable_fraction(r) for r in rs])
        xs_all.append(x)
        colour = f"C{i % 10}"
        marker = _MARKERS[i % len(_MARKERS)]
        ax.errorbar(x, y, yerr=2 * se, fmt="none", ecolor=colour, capsize=2, alpha=0.8)
        for part, fill in (
            (share >= 1.0, "full"),
            (share <= 0.0, "none"),
            ((share > 0.0) & (share < 1.0), "left"),
        ):
            if part.any():
                fills.add(fill)
                ax.plot(
                    x[part],
                    y[part],
                    linestyle="none",
                    marker=marker,
                    ms=6.5,
                    color=colour,
                    markeredgecolor=colour,
                    fillstyle=fill,
                    markerfacecoloralt="white",
                    **({"markerfacecolor": "white"} if fill == "none" else {}),
                )
        handles.append(Line2D([], [], color=colour, marker=marker, linestyle="none", label=label))
        if first.error != "additive" or subsets:
            ax.plot(x, [r.predicted_rms for r in rs], "x", color="k", ms=6, alpha=0.8)
    xs = np.concatenate(xs_all)
    if first.error == "additive":
        grid = np.linspace(0.95 * xs.min(), 1.05 * xs.max(), 50)
        ax.plot(grid, first.sigma * grid, "k--", lw=1)
        handles.append(Line2D([], [], color="k", linestyle="--", label="analytic: σ · CDOP"))
    if subsets:
        handles.append(
            Line2D(
                [],
                [],
                color="k",
                marker="x",
                linestyle="none",
                label="analytic for the thrusters firing (pinv may leave some at 0)",
            )
        )
    elif first.error != "additive":
        handles.append(Line2D([], [], color="k", marker="x", linestyle="none", label="analytic"))
    grey = {"color": "0.35", "marker": "o", "linestyle": "none"}
    legend_fill = {
        "full": ({}, "filled: executable"),
        "none": ({"markerfacecolor": "white"}, "hollow: not executable (out of limits / failed)"),
        "left": (
            {"fillstyle": "left", "markerfacecoloralt": "white"},
            "half: some sampled subsets not executable",
        ),
    }
    for fill in ("full", "none", "left"):
        if fill in fills:
            extra, text = legend_fill[fill]
            handles.append(Line2D([], [], **grey, **extra, label=text))
    if subsets:
        ax.set_xlabel("CDOP of the subset group (as in thrustalloc cdop)")
        who = "pinv over rank-6 thruster subsets, by CDOP group"
    else:
        ax.set_xlabel("CDOP of the thrusters each answer fires")
        who = "allocators " + ", ".join(groups)
    ax.set_ylabel("RMS wrench error |E| (N·m and N in one norm)")
    model = _model_text(first.error, first.sigma)
    ax.set_title(title or f"Allocation error against CDOP: {who}\n{model}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(handles=handles, fontsize=8, loc="best")
    fig.tight_layout()
    return fig

"""Figure 1 of Yue & Duan 2011: allocation error against CDOP under random execution error."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from thrustalloc.montecarlo import MonteCarloRecord, SubsetGroupRecord
from thrustalloc.plots._mpl import require_matplotlib

__all__ = ["plot_execution_error"]

_MARKERS = "osD^vP*Xhp<>"


def _model_text(error: str, sigma: float) -> str:
    if error == "additive":
        return f"additive thrust error, σ = {sigma:.3g} N"
    if error == "proportional":
        return f"proportional thrust error, σ = {100 * sigma:.3g} %"
    return f"direction error {np.degrees(sigma):.3g}°"


def plot_execution_error(
    records: Sequence[MonteCarloRecord] | Sequence[SubsetGroupRecord],
    *,
    ax: Any = None,
    title: str | None = None,
) -> Any:
    """Plot Monte Carlo RMS allocation error against the CDOP of the thrusters taking part.

    Parameters
    ----------
    records : sequence of MonteCarloRecord or SubsetGroupRecord
        From :func:`thrustalloc.monte_carlo` (one marker per allocator) or
        :func:`thrustalloc.montecarlo.subset_study` (one marker per subset size).
    ax : matplotlib Axes, optional
        Draw into it; default: a new figure.
    title : str, optional
        Default: names the error model.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    Error bars are 2 standard errors. Hollow markers are answers real thrusters cannot
    execute (status ``out_of_limits`` or ``failed``), simulated as the paper does. For the
    additive model the analytic line ``RMS |E| = sigma * CDOP`` is drawn; for the other
    models, whose prediction depends on the thrusts, each analytic value is a black cross.
    """
    plt = require_matplotlib()
    if not records:
        raise ValueError("plot_execution_error: no records")
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 4.6))
    else:
        fig = ax.figure
    first = records[0]
    subsets = isinstance(first, SubsetGroupRecord)
    key = (lambda r: f"{r.size} thrusters") if subsets else (lambda r: r.allocator)
    groups: dict[str, list[Any]] = {}
    for r in records:
        groups.setdefault(key(r), []).append(r)
    xs_all = []
    for i, (label, rs) in enumerate(groups.items()):
        x = np.array([r.active_cdop if subsets else r.cdop for r in rs])
        y = np.array([r.rms_error for r in rs])
        se = np.array([r.rms_se for r in rs])
        xs_all.append(x)
        colour = f"C{i % 10}"
        marker = _MARKERS[i % len(_MARKERS)]
        ok = np.array([subsets or r.status in ("optimal", "saturated") for r in rs])
        for part, face, note in ((ok, colour, ""), (~ok, "white", ", thrusts out of limits")):
            if part.any():
                ax.errorbar(
                    x[part],
                    y[part],
                    yerr=2 * se[part],
                    fmt=marker,
                    color=colour,
                    mfc=face,
                    ms=6,
                    capsize=2,
                    label=f"{label} (Monte Carlo{note})",
                    alpha=0.9,
                )
        if first.error != "additive":
            ax.plot(
                x,
                [r.predicted_rms for r in rs],
                "x",
                color="k",
                ms=7,
                label="analytic" if i == 0 else None,
            )
    xs = np.concatenate(xs_all)
    if first.error == "additive":
        grid = np.linspace(0.95 * xs.min(), 1.05 * xs.max(), 50)
        ax.plot(grid, first.sigma * grid, "k--", lw=1, label="analytic: σ · CDOP")
    ax.set_xlabel("CDOP of the thrusters taking part (wrench error per unit thrust error)")
    ax.set_ylabel("RMS allocation error |E| (N·m and N, one norm)")
    model = _model_text(first.error, first.sigma)
    ax.set_title(title or f"Allocation error against CDOP — {model}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig

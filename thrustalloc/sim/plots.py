"""Figures of closed-loop runs (matplotlib, imported when a figure is drawn)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from thrustalloc.plots._mpl import require_matplotlib

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from thrustalloc.sim.results import SimResult
    from thrustalloc.sim.scenario import Settling

__all__ = ["plot_simulation"]


def _floor(values: np.ndarray, floor: float) -> np.ndarray:
    return np.maximum(values, floor)


def plot_simulation(
    results: Sequence[SimResult],
    labels: Sequence[str] | None = None,
    settling: Settling | None = None,
) -> Figure:
    """Attitude and position error against time for every run, and thrust histories.

    The top two panels overlay every run (log scale; errors below 1e-6 drawn at
    1e-6, the settling thresholds dashed). Below, one panel per run shows the thrust
    each thruster commands (continuous thrust) or its on-time (pulsed), against time.

    Parameters
    ----------
    results : sequence of SimResult
        The runs, e.g. from :func:`thrustalloc.sim.simulate`.
    labels : sequence of str, optional
        Legend labels; default the allocator names.
    settling : Settling, optional
        Thresholds drawn as dashed lines.
    """
    plt = require_matplotlib()
    labels = list(labels) if labels is not None else [r.allocator for r in results]
    k = len(results)
    fig, axes = plt.subplots(
        2 + k, 1, figsize=(9, 5 + 1.9 * k), sharex=True, constrained_layout=True
    )
    ax_att, ax_pos = axes[0], axes[1]
    styles = ("-", "--", ":", "-.")
    for j, (r, label) in enumerate(zip(results, labels)):
        rec = r.record
        # runs that coincide stay visible: each its own dash pattern, later ones thinner
        kw = {"label": label, "ls": styles[j % 4], "lw": 1.8 - 0.3 * (j % 4)}
        ax_att.semilogy(rec.time, _floor(rec.attitude_error_deg, 1e-6), **kw)
        ax_pos.semilogy(rec.time, _floor(rec.position_error_m, 1e-6), **kw)
    if settling is not None:
        ax_att.axhline(settling.attitude_deg, color="k", ls="--", lw=0.8, label="threshold")
        ax_pos.axhline(settling.position_m, color="k", ls="--", lw=0.8, label="threshold")
    ax_att.set_ylabel("attitude error (°)")
    ax_pos.set_ylabel("position error (m)")
    ax_att.set_title(f"{results[0].scenario}: errors to the target" if results else "")
    ax_att.legend(loc="upper right", fontsize="small", ncols=min(k + 1, 5))
    ax_pos.legend(loc="upper right", fontsize="small", ncols=min(k + 1, 5))
    for ax in (ax_att, ax_pos):
        ax.grid(True, which="both", alpha=0.3)
    for ax, r, label in zip(axes[2:], results, labels):
        rec = r.record
        t = rec.time[:-1]
        pulsed = rec.on_times is not None
        values = rec.on_times * 1e3 if pulsed else rec.thrusts * 1e3  # type: ignore[operator]
        cmap = plt.get_cmap("tab20")
        names = rec.names or tuple(f"#{i + 1}" for i in range(values.shape[1]))
        for i in range(values.shape[1]):
            ax.step(t, values[:, i], where="post", lw=0.7, color=cmap(i % 20), label=names[i])
        if values.shape[1] <= 20:
            ax.legend(loc="upper right", fontsize="x-small", ncols=10, handlelength=1.0)
        ax.set_ylabel("on-time (ms)" if pulsed else "thrust (mN)")
        ax.set_title(
            f"{label}: {'on-time' if pulsed else 'commanded thrust'} of each of the "
            f"{values.shape[1]} thrusters",
            fontsize="small",
        )
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return fig

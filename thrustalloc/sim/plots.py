"""Figures of closed-loop runs (matplotlib, imported when a figure is drawn)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from thrustalloc.plots._mpl import require_matplotlib

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from thrustalloc.sim.results import SimResult
    from thrustalloc.sim.scenario import Scenario, Settling

__all__ = [
    "THRUSTER_STYLES",
    "plot_cdop_errors",
    "plot_simulation",
    "pulse_text",
    "thruster_style",
]


def _floor(values: np.ndarray, floor: float) -> np.ndarray:
    return np.maximum(values, floor)


#: Line styles of the thruster histories, in turn after each round of the colours.
THRUSTER_STYLES = ("-", "--", ":", "-.")


def thruster_style(i: int) -> tuple[Any, str]:
    """Colour and line style of thruster ``i``: ten colours, then the next line style.

    Any 40 thrusters get 40 different pairs (paper16: ten solid lines, six dashed).

    Examples
    --------
    >>> [thruster_style(i)[1] for i in (0, 9, 10, 15)]
    ['-', '-', '--', '--']
    """
    import matplotlib

    colour = matplotlib.colormaps["tab10"](i % 10)
    return colour, THRUSTER_STYLES[(i // 10) % len(THRUSTER_STYLES)]


def pulse_text(scenario: Scenario | None, pulsed: bool) -> str:
    """How the thrusters fire, for a title: continuous, or the pulse mode and its options.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario
    >>> pulse_text(default_scenario(pulses={"mode": "schmitt", "min_on_time": 0.02}), True)
    'pulsed: schmitt, min_on_time 0.02'
    """
    pulses = None if scenario is None else scenario.pulses
    if pulses is None:
        return "pulsed" if pulsed else "continuous thrust"
    opts = [f"{k} {v}" for k, v in pulses.items() if k != "mode"]
    return ", ".join([f"pulsed: {pulses.get('mode', 'default mode')}", *opts])


def _mark_events(axes: Sequence[Any], scenario: Scenario | None) -> None:
    """A black line at each failure (solid) and at its detection (dotted), on every panel."""
    if scenario is None:
        return
    for ev in scenario.events:
        what = "off" if ev.kind == "off" else f"stuck at {ev.thrust:g} N"
        for k, ax in enumerate(axes):
            first = k == 0
            ax.axvline(
                ev.time,
                color="k",
                lw=1.0,
                ls="-",
                label=f"{ev.thruster} {what} at {ev.time:g} s" if first else None,
            )
            ax.axvline(
                ev.time + ev.delay,
                color="k",
                lw=1.0,
                ls=":",
                label=f"{ev.thruster} detected at {ev.time + ev.delay:g} s" if first else None,
            )


def plot_simulation(
    results: Sequence[SimResult],
    labels: Sequence[str] | None = None,
    settling: Settling | None = None,
    scenario: Scenario | None = None,
) -> Figure:
    """Attitude and position error against time for every run, and thrust histories.

    The top two panels overlay every run (log scale; errors below 1e-6 drawn at
    1e-6), with the settling thresholds dashed and their values in the legend; the title
    says how the thrusters fire (continuous, or the pulse mode and its options). Below,
    one panel per run shows the thrust each thruster commands (continuous thrust) or its
    on-time (pulsed), against time, each thruster its own colour and line style
    (:func:`thruster_style`). Failures (solid black) and their detection by the allocator
    (dotted black) are marked on every panel.

    Parameters
    ----------
    results : sequence of SimResult
        The runs, e.g. the :class:`~thrustalloc.sim.Simulation` of
        :func:`thrustalloc.sim.simulate` (whose scenario is then the default of
        ``scenario``).
    labels : sequence of str, optional
        Legend labels; default the allocator names.
    settling : Settling, optional
        Thresholds drawn as dashed lines; default the scenario's.
    scenario : Scenario, optional
        Gives the pulse mode, the events and the thresholds.
    """
    plt = require_matplotlib()
    scenario = scenario if scenario is not None else getattr(results, "scenario", None)
    if settling is None and scenario is not None:
        settling = scenario.settling
    labels = list(labels) if labels is not None else [r.allocator for r in results]
    k = len(results)
    fig, axes = plt.subplots(
        2 + k, 1, figsize=(9, 5 + 1.9 * k), sharex=True, constrained_layout=True, squeeze=False
    )
    axes = axes[:, 0]
    ax_att, ax_pos = axes[0], axes[1]
    styles = ("-", "--", ":", "-.")
    for j, (r, label) in enumerate(zip(results, labels, strict=True)):
        rec = r.record
        # runs that coincide stay visible: each its own dash pattern, later ones thinner
        kw = {"label": label, "ls": styles[j % 4], "lw": 1.8 - 0.3 * (j % 4)}
        ax_att.semilogy(rec.time, _floor(rec.attitude_error_deg, 1e-6), **kw)
        ax_pos.semilogy(rec.time, _floor(rec.position_error_m, 1e-6), **kw)
    if settling is not None:
        a, p = settling.attitude_deg, settling.position_m
        ax_att.axhline(a, color="k", ls="--", lw=0.8, label=f"threshold {a:g}°")
        ax_pos.axhline(p, color="k", ls="--", lw=0.8, label=f"threshold {p:g} m")
    _mark_events(axes, scenario)
    ax_att.set_ylabel("attitude error (°)")
    ax_pos.set_ylabel("position error (m)")
    pulsed = any(r.record.on_times is not None for r in results)
    name = results[0].scenario if results else ""
    ax_att.set_title(f"{name}: errors to the target; {pulse_text(scenario, pulsed)}")
    ax_att.legend(loc="upper right", fontsize="small", ncols=min(k + 1, 5))
    ax_pos.legend(loc="upper right", fontsize="small", ncols=min(k + 1, 5))
    for ax in (ax_att, ax_pos):
        ax.grid(True, which="both", alpha=0.3)
    for ax, r, label in zip(axes[2:], results, labels, strict=True):
        _thrust_panel(ax, r, label)
    axes[-1].set_xlabel("time (s)")
    return fig


def _thrust_panel(ax: Any, result: SimResult, label: str) -> None:
    """Each thruster's commanded thrust, or on-time when pulsed, against time."""
    rec = result.record
    t = rec.time[:-1]
    pulsed = rec.on_times is not None
    values = rec.on_times * 1e3 if pulsed else rec.thrusts * 1e3  # type: ignore[operator]
    names = rec.names or tuple(f"#{i + 1}" for i in range(values.shape[1]))
    for i in range(values.shape[1]):
        colour, ls = thruster_style(i)
        ax.step(t, values[:, i], where="post", lw=0.8, color=colour, ls=ls, label=names[i])
    if values.shape[1] <= 40:
        ax.legend(loc="upper right", fontsize="x-small", ncols=8, handlelength=2.0)
    ax.set_ylabel("on-time (ms)" if pulsed else "thrust (mN)")
    ax.set_title(
        f"{label}: {'on-time' if pulsed else 'commanded thrust'} of each of the "
        f"{values.shape[1]} thrusters",
        fontsize="small",
    )
    ax.grid(True, alpha=0.3)


_METRIC_LABELS = {
    "rms_attitude_error_deg": "RMS pointing error (°)",
    "rms_position_error_m": "RMS position error (m)",
    "final_attitude_error_deg": "final pointing error (°)",
    "final_position_error_m": "final position error (m)",
    "fuel_Ns": "fuel (N·s)",
}


def plot_cdop_errors(
    rows: Sequence[Mapping[str, Any]],
    fit: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    log: Sequence[str] = (),
) -> Figure:
    """Errors of a closed-loop CDOP study against each run's mean active-set CDOP.

    One row of panels per error size (``sigma_N``), one panel per error of ``metrics``:
    every run a small dot, each allocator's mean a large marker with its 95 % interval
    (hollow for an allocator left out of the fit), and the least-squares line over the
    runs of the allocators in ``fit``; each title gives the slope with its interval and
    Spearman's rank correlation with its 95 % interval
    (:func:`~thrustalloc.sim.study_stats.cdop_statistics` of those runs).

    Parameters
    ----------
    rows : sequence of mapping
        The runs (:func:`~thrustalloc.sim.cdop_study.cdop_campaign` or
        :func:`~thrustalloc.sim.cdop_study.read_rows`).
    fit : sequence of str, optional
        Allocators whose runs the statistics and the line are of; default all.
    metrics : sequence of str, optional
        Any of :data:`~thrustalloc.sim.study_stats.STATISTICS_OF`; default
        :data:`~thrustalloc.sim.study_stats.METRICS`.
    log : sequence of str, optional
        Metrics whose axes are logarithmic (errors that span decades between allocators).
    """
    from thrustalloc.sim.study_stats import METRICS, cdop_statistics

    plt = require_matplotlib()
    metrics = list(metrics or METRICS)
    labels = list(dict.fromkeys(str(r["allocator"]) for r in rows))
    fitted = set(labels if fit is None else fit)
    sigmas = sorted({float(r.get("sigma_N", math.nan)) for r in rows}, reverse=True)
    fig, axes = plt.subplots(
        len(sigmas),
        len(metrics),
        figsize=(3.6 * len(metrics), 3.4 * len(sigmas)),
        constrained_layout=True,
        squeeze=False,
    )
    colours = plt.get_cmap("tab10")
    for row_axes, sigma in zip(axes, sigmas, strict=True):
        mine = [r for r in rows if math.isnan(sigma) or float(r.get("sigma_N", math.nan)) == sigma]
        used = [r for r in mine if str(r["allocator"]) in fitted]
        stats = cdop_statistics(used, n_boot=500)
        every = stats if len(used) == len(mine) else cdop_statistics(mine, n_boot=500)
        for ax, metric in zip(row_axes, metrics, strict=True):
            means = every[metric]["by_allocator"]
            _cdop_panel(ax, (mine, used), (stats[metric], means), metric, labels, fitted, colours)
            if metric in log:
                ax.set_yscale("log")
            st = stats[metric]
            ax.set_title(
                f"sigma {sigma:g} N: slope {st['slope']:.3g} "
                f"[{st['slope_ci95'][0]:.3g}, {st['slope_ci95'][1]:.3g}]\n"
                f"Spearman ρ = {st['spearman_rho']:.2f} "
                f"[{st['spearman_ci95'][0]:.2f}, {st['spearman_ci95'][1]:.2f}]"
                f" ({st['runs']} runs)",
                fontsize="small",
            )
    axes[0, 0].legend(fontsize="x-small", loc="best")
    return fig


def _cdop_panel(
    ax: Any,
    runs: tuple[Sequence[Mapping[str, Any]], Sequence[Mapping[str, Any]]],
    numbers: tuple[Mapping[str, Any], Mapping[str, Any]],
    metric: str,
    labels: Sequence[str],
    fitted: set[str],
    colours: Any,
) -> None:
    """One panel of :func:`plot_cdop_errors`: runs, allocator means, the fitted line.

    ``runs`` are every run and those of the fit; ``numbers`` the statistics of the fit
    and every allocator's mean with its interval.
    """
    rows, used = runs
    stats, means = numbers
    for k, label in enumerate(labels):
        mine = [r for r in rows if str(r["allocator"]) == label]
        x = np.array([float(r["mean_cdop"]) for r in mine])
        y = np.array([float(r[metric]) for r in mine])
        colour = colours(k % 10)
        ax.plot(x, y, ".", color=colour, alpha=0.35, ms=4)
        m, (lo, hi) = means[label]["mean"], means[label]["mean_ci95"]
        name = label if label in fitted else f"{label} (not in the fit)"
        ax.errorbar(
            [float(np.mean(x))],
            [m],
            yerr=[[m - lo], [hi - m]],
            fmt="o",
            ms=8,
            capsize=4,
            color=colour,
            mec="k",
            mfc=colour if label in fitted else "none",
            label=name,
        )
    x_used = np.array([float(r["mean_cdop"]) for r in used])
    y_used = np.array([float(r[metric]) for r in used])
    xs = np.linspace(x_used.min(), x_used.max(), 2)
    ax.plot(xs, np.nanmean(y_used) + stats["slope"] * (xs - x_used.mean()), "k--", lw=1)
    ax.set_xlabel("mean active-set CDOP")
    ax.set_ylabel(_METRIC_LABELS.get(metric, metric))
    ax.grid(True, alpha=0.3)

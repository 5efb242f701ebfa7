"""Figures of a :class:`~thrustalloc.compare_allocators.Comparison`.

:func:`plot_thrusts` shows every thruster's thrust per allocator and demand against its
limits (a ``failed`` answer draws no bars); :func:`plot_cdop_error` shows the CDOP of
each answer's active thrusters against its wrench error. Both return a matplotlib
``Figure``; :func:`save_figure` writes PNG, SVG or PDF by extension. matplotlib is
imported when a figure is drawn, never at import.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thrustalloc.allocation import LIMIT_RTOL
from thrustalloc.errors import OptionError
from thrustalloc.plots._mpl import require_matplotlib

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from thrustalloc.compare_allocators import CompareRecord, Comparison

__all__ = [
    "FIGURE_FORMATS",
    "check_figure_path",
    "plot_cdop_error",
    "plot_thrusts",
    "save_figure",
]

#: File extensions :func:`save_figure` writes.
FIGURE_FORMATS = (".png", ".svg", ".pdf")

_BAD = "#d62728"  # out-of-limit highlight
_LIMIT = "#444444"
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h")


def check_figure_path(path: str | Path) -> Path:
    """Return ``path`` if its extension is one of :data:`FIGURE_FORMATS`.

    Raises
    ------
    OptionError
        For any other extension, listing the valid ones.

    Examples
    --------
    >>> from thrustalloc.plots import check_figure_path
    >>> check_figure_path("thrusts.svg").suffix
    '.svg'
    """
    p = Path(path)
    if p.suffix.lower() not in FIGURE_FORMATS:
        raise OptionError(
            f"figure file {str(p)!r}: unknown extension {p.suffix or '(none)'!r}; "
            f"use one of {', '.join(FIGURE_FORMATS)}"
        )
    return p


def save_figure(fig: Figure, path: str | Path, dpi: int = 150) -> Path:
    """Write ``fig`` as PNG, SVG or PDF (by extension) and close it.

    Raises
    ------
    OptionError
        For an extension not in :data:`FIGURE_FORMATS`, or when the file cannot be
        written (one line, no traceback from the command line).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import thrustalloc as ta
    >>> from thrustalloc.plots import plot_layout, save_figure
    >>> fig = plot_layout(ta.load_config("paper16"))
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = save_figure(fig, Path(folder) / "layout.png")  # written, then closed
    ...     path.stat().st_size > 0
    True
    """
    p = check_figure_path(path)
    plt = require_matplotlib()
    try:
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
    except OSError as exc:  # a missing folder, a directory, a full disk
        raise OptionError(f"{p}: cannot write the figure: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return p


def _colours(names: Sequence[str]) -> dict[str, Any]:
    plt = require_matplotlib()
    cmap = plt.get_cmap("tab10")
    # tab10 index 3 is red: keep red for out-of-limit bars only
    palette = [cmap(i) for i in (0, 1, 2, 4, 5, 6, 7, 8, 9)]
    return {name: palette[k % len(palette)] for k, name in enumerate(names)}


def _wrench_text(wrench: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:g}" for v in wrench) + "]"


def _out_of_limits(r: CompareRecord) -> np.ndarray:
    slack = LIMIT_RTOL * r.f_max
    return (r.thrusts < r.f_min - slack) | (r.thrusts > r.f_max + slack)


_SHORT = {
    "optimal": "optimal",
    "saturated": "saturated",
    "out_of_limits": "off-limit",
    "failed": "failed (no bars)",
}


def _answered(r: CompareRecord) -> bool:
    """A record with an answer to draw: a ``failed`` one has none, whatever it holds."""
    return r.answered


def _legend_name(result: Comparison, allocator: str, demands: Sequence[str]) -> str:
    """The allocator's legend label, saying so when it failed on every demand drawn."""
    if any(_answered(result.record(d, allocator)) for d in demands):
        return allocator
    return f"{allocator} (failed: nothing drawn)"


def plot_thrusts(
    result: Comparison,
    demands: Sequence[str] | None = None,
    allocators: Sequence[str] | None = None,
) -> Figure:
    """Thrust of every thruster, per allocator, one panel per demand, against the limits.

    Bars are grouped by thruster (one colour per allocator). Dashed lines mark each
    thruster's ``f_min`` and ``f_max``; bars outside them have a red edge and hatching.
    A ``failed`` answer (no answer) draws no bars, whatever thrusts it carries.
    Failed-off thrusters are shaded grey, stuck-on ones labelled. Each panel's title
    gives the demanded wrench and every allocator's status.

    Parameters
    ----------
    result : Comparison
        From :func:`thrustalloc.compare_allocators.compare`.
    demands, allocators : sequence of str, optional
        Subsets to draw (default: all, in the comparison's order).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.plots import require_matplotlib
    >>> config = ta.load_config("paper16")
    >>> result = ta.compare(config, ta.load_demands("paper-table1"), ["lp", "qp"])
    >>> from thrustalloc.plots import plot_thrusts
    >>> fig = plot_thrusts(result)
    >>> len(fig.axes)  # one panel per demand
    5
    >>> require_matplotlib().close(fig)
    """
    plt = require_matplotlib()
    from matplotlib.patches import Patch

    cfg = result.config
    demands = list(demands) if demands is not None else list(result.demands.names)
    allocators = list(allocators) if allocators is not None else list(result.allocators)
    colours = _colours(allocators)
    n, k = cfg.n, len(allocators)
    width = 0.84 / k
    x = np.arange(n)
    fig, axes = plt.subplots(
        len(demands),
        1,
        sharex=True,
        figsize=(max(8.0, 0.62 * n + 2.0), 1.0 + 2.1 * len(demands)),
        squeeze=False,
        layout="constrained",
    )
    wrenches = dict(zip(result.demands.names, result.demands.wrenches))
    failed = set(result.failures.failed_index.tolist())
    stuck = dict(zip(result.failures.stuck_index.tolist(), result.failures.stuck_thrust))
    any_bad = False
    for ax, demand in zip(axes[:, 0], demands):
        statuses = []
        for j, name in enumerate(allocators):
            r = result.record(demand, name)
            statuses.append(f"{name}: {_SHORT.get(r.status.value, r.status.value)}")
            if not _answered(r):
                continue
            pos = x - 0.42 + width * (j + 0.5)
            bad = _out_of_limits(r)
            any_bad |= bool(bad.any())
            ax.bar(pos[~bad], r.thrusts[~bad], width, color=colours[name], linewidth=0)
            if bad.any():
                ax.bar(
                    pos[bad],
                    r.thrusts[bad],
                    width,
                    color=colours[name],
                    edgecolor=_BAD,
                    linewidth=1.2,
                    hatch="////",
                )
        ax.hlines(cfg.f_max, x - 0.46, x + 0.46, colors=_LIMIT, linestyles="--", linewidth=1)
        ax.hlines(cfg.f_min, x - 0.46, x + 0.46, colors=_LIMIT, linestyles="--", linewidth=1)
        ax.axhline(0.0, color="black", linewidth=0.6)
        for i in failed:
            ax.axvspan(i - 0.5, i + 0.5, color="0.85", zorder=0)
        for i, f in stuck.items():
            ax.annotate(
                "stuck",
                (i, f),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
            )
        ax.set_title(f"{demand}: C = {_wrench_text(wrenches[demand])}", loc="left", fontsize=10)
        ax.set_title("   ".join(statuses), loc="right", fontsize=8)
        ax.set_ylabel("thrust (N)")
        ax.grid(axis="y", linewidth=0.4, alpha=0.6)
        ax.set_xlim(-0.6, n - 0.4)
    bottom = axes[-1, 0]
    bottom.set_xticks(x)
    bottom.set_xticklabels(cfg.names, rotation=90 if max(map(len, cfg.names)) > 4 else 0)
    bottom.set_xlabel("thruster")
    handles: list[Any] = [
        Patch(color=colours[a], label=_legend_name(result, a, demands)) for a in allocators
    ]
    handles.append(
        plt.Line2D([], [], color=_LIMIT, linestyle="--", label="f_min, f_max (each thruster)")
    )
    if any_bad:
        handles.append(
            Patch(facecolor="white", edgecolor=_BAD, hatch="////", label="outside limits")
        )
    if failed:
        handles.append(Patch(color="0.85", label="failed off"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 8))
    fig.suptitle(
        f"Thrusts per allocator against the limits ({cfg.n} thrusters; wrench "
        "[Tx, Ty, Tz] N·m, [Fx, Fy, Fz] N)",
        fontsize=11,
    )
    return fig


def plot_cdop_error(result: Comparison, allocators: Sequence[str] | None = None) -> Figure:
    """CDOP of each answer's active thrusters against its wrench error.

    Two panels: torque residual norm (N·m) and force residual norm (N), log scale,
    against CDOP. Colour is the allocator, marker shape the demand; hollow markers are
    answers real thrusters cannot execute (out of limits); ``failed`` records have no
    answer and are not drawn. A residual of exactly 0 is drawn on the dotted line at
    the bottom of the panel.

    Parameters
    ----------
    result : Comparison
        From :func:`thrustalloc.compare_allocators.compare`.
    allocators : sequence of str, optional
        Subset to draw (default: all).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.plots import require_matplotlib
    >>> config = ta.load_config("paper16")
    >>> result = ta.compare(config, ta.load_demands("paper-table1"), ["lp", "qp"])
    >>> from thrustalloc.plots import plot_cdop_error
    >>> fig = plot_cdop_error(result)
    >>> [ax.get_title() for ax in fig.axes]
    ['Torque residual', 'Force residual']
    >>> require_matplotlib().close(fig)
    """
    plt = require_matplotlib()
    allocators = list(allocators) if allocators is not None else list(result.allocators)
    colours = _colours(allocators)
    markers = {d: _MARKERS[i % len(_MARKERS)] for i, d in enumerate(result.demands.names)}
    recs = [r for r in result.records if r.allocator in allocators and _answered(r)]
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.6), layout="constrained")
    parts = (
        ("residual_torque", "torque error ‖ΔT‖ (N·m)"),
        ("residual_force", "force error ‖ΔF‖ (N)"),
    )
    for ax, (attr, label) in zip(axes, parts):
        values = np.array([getattr(r, attr) for r in recs])
        positive = values[values > 0]
        floor = 10 ** np.floor(np.log10(positive.min()) - 1) if positive.size else 1e-18
        for r, v in zip(recs, values):
            c = colours[r.allocator]
            ax.plot(
                r.cdop,
                max(v, floor),
                linestyle="none",
                marker=markers[r.demand],
                markersize=8,
                markeredgecolor=c,
                markerfacecolor=c if r.valid else "none",
                markeredgewidth=1.4,
                alpha=0.85,
            )
        ax.set_yscale("log")
        ax.axhline(floor, color="0.5", linestyle=":", linewidth=1)
        ax.annotate(
            "exactly 0",
            (0.005, floor),
            xycoords=("axes fraction", "data"),
            xytext=(0, 2),
            textcoords="offset points",
            fontsize=7,
            color="0.4",
        )
        ax.set_xlabel("CDOP of the active thrusters")
        ax.set_ylabel(label)
        ax.grid(linewidth=0.4, alpha=0.6, which="major")
    axes[0].set_title("Torque residual", fontsize=10)
    axes[1].set_title("Force residual", fontsize=10)
    handles: list[Any] = [
        plt.Line2D(
            [],
            [],
            color=colours[a],
            marker="o",
            linestyle="none",
            label=_legend_name(result, a, result.demands.names),
        )
        for a in allocators
    ]
    handles += [
        plt.Line2D([], [], color="0.3", marker=m, linestyle="none", label=d)
        for d, m in markers.items()
    ]
    handles.append(
        plt.Line2D(
            [],
            [],
            color="0.3",
            marker="o",
            markerfacecolor="none",
            linestyle="none",
            label="hollow: out of limits",
        )
    )
    fig.legend(handles=handles, loc="outside right center", fontsize=8)
    fig.suptitle("Wrench error against CDOP of the thrusters each allocator fires", fontsize=11)
    return fig

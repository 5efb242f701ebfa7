"""The thruster layout in 3D: :func:`plot_layout`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from thrustalloc.plots._mpl import require_matplotlib

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from thrustalloc.config import ThrusterConfig

__all__ = ["plot_layout"]

_WORKING = "#1f77b4"
_ACTIVE = "#2ca02c"
_FAILED = "#7f7f7f"
_STUCK = "#ff7f0e"


def plot_layout(
    config: ThrusterConfig,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | Iterable[str | int] = (),
    active: Iterable[int] | None = None,
    title: str | None = None,
    elev: float = 24.0,
    azim: float = -58.0,
) -> Figure:
    """Thruster positions and directions in the body frame, with names.

    Each thruster is a dot at its position with an arrow along the direction it pushes
    the spacecraft, its name at the arrow's tip. The centre of mass and the body axes
    are drawn at ``com``.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    failed : iterable of str or int
        Thrusters failed off, drawn grey and dashed.
    stuck : mapping or iterable of str or int
        Thrusters stuck on, drawn orange (with their thrust when a mapping is given).
    active : iterable of int, optional
        Indices of thrusters to highlight as active (e.g. ``Allocation.active``).
    title : str, optional
        Figure title (default: the number of thrusters).
    elev, azim : float
        View angles, degrees (matplotlib's ``view_init``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = require_matplotlib()
    failed_idx = set(config.index(list(failed)).tolist())
    stuck_map = dict(stuck) if isinstance(stuck, Mapping) else dict.fromkeys(stuck)
    stuck_idx = dict(zip(config.index(list(stuck_map)).tolist(), stuck_map.values()))
    active_idx = set(int(i) for i in active) if active is not None else None

    pos = config.positions
    span = float(np.ptp(np.vstack([pos, config.com[None, :]]), axis=0).max()) or 1.0
    arrow = 0.3 * span
    fig = plt.figure(figsize=(8.5, 7.5), layout="constrained")
    ax: Any = fig.add_subplot(projection="3d")

    def style(i: int) -> tuple[str, str, str]:
        if i in failed_idx:
            return _FAILED, "--", "failed off"
        if i in stuck_idx:
            return _STUCK, "-", "stuck on"
        if active_idx is not None and i in active_idx:
            return _ACTIVE, "-", "active"
        return _WORKING, "-", "working" if active_idx is None else "idle"

    seen: dict[str, Any] = {}
    for i, (p, e) in enumerate(zip(pos, config.directions)):
        colour, ls, label = style(i)
        ax.quiver(
            *p,
            *(arrow * e),
            color=colour,
            linestyle=ls,
            linewidth=1.6,
            arrow_length_ratio=0.15,
        )
        seen.setdefault(label, plt.Line2D([], [], color=colour, linestyle=ls, linewidth=1.6))
        tip = p + 1.18 * arrow * e
        text = config.names[i]
        if i in stuck_idx and stuck_idx[i] is not None:
            text += f" ({stuck_idx[i]:g} N)"
        ax.text(*tip, text, fontsize=8, color=colour, ha="center", va="center")
    mounts = np.unique(pos, axis=0)
    ax.scatter(*mounts.T, color="black", s=18, depthshade=False)
    ax.scatter(*config.com, color="black", marker="+", s=80)
    for k, axis_label in enumerate("xyz"):
        d = np.zeros(3)
        d[k] = 0.18 * span
        ax.plot(*np.column_stack([config.com, config.com + d]), color="black", linewidth=0.8)
        ax.text(*(config.com + 1.15 * d), axis_label, fontsize=8, color="black")
    pts = np.vstack([pos, pos + 1.3 * arrow * config.directions, config.com[None, :]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, float((hi - lo).max()) / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    handles = list(seen.values())
    labels = list(seen)
    handles.append(plt.Line2D([], [], color="black", marker=".", linestyle="none"))
    labels.append("thruster position")
    handles.append(plt.Line2D([], [], color="black", marker="+", linestyle="none"))
    labels.append("centre of mass, body axes")
    ax.legend(handles, labels, loc="upper left", fontsize=8)
    ax.set_title(
        title or f"Thruster layout: {config.n} thrusters (arrows: force on the spacecraft)",
        fontsize=11,
    )
    return fig

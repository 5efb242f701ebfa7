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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.plots import plot_layout, require_matplotlib
    >>> fig = plot_layout(ta.load_config("paper16"), failed=["T1"])
    >>> fig.axes[0].get_title()[:30]
    'Thruster layout: 16 thrusters '
    >>> require_matplotlib().close(fig)
    """
    plt = require_matplotlib()
    failed_idx = set(config.index(list(failed)).tolist())
    stuck_map = dict(stuck) if isinstance(stuck, Mapping) else dict.fromkeys(stuck)
    stuck_idx = dict(zip(config.index(list(stuck_map)).tolist(), stuck_map.values()))
    active_idx = {int(i) for i in active} if active is not None else None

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
    labels: list[tuple[np.ndarray, np.ndarray, str, str]] = []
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
        text = config.names[i]
        if i in stuck_idx and stuck_idx[i] is not None:
            text += f" ({stuck_idx[i]:g} N)"
        labels.append((p, p + arrow * e, text, colour))
    mounts = np.unique(pos, axis=0)
    ax.scatter(*mounts.T, color="black", s=18, depthshade=False)
    ax.scatter(*config.com, color="black", marker="+", s=80)
    for k, axis_label in enumerate("xyz"):
        d = np.zeros(3)
        d[k] = 0.18 * span
        ax.plot(*np.column_stack([config.com, config.com + d]), color="black", linewidth=0.8)
        ax.text(*(config.com + 1.15 * d), axis_label, fontsize=8, color="black")
    # room beyond the arrow tips for the names
    pts = np.vstack([pos, pos + 1.6 * arrow * config.directions, config.com[None, :]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, float((hi - lo).max()) / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    _place_labels(fig, ax, labels)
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


def _place_labels(
    fig: Any, ax: Any, labels: list[tuple[np.ndarray, np.ndarray, str, str]]
) -> None:
    """Name each arrow at its tip, pushed outwards along the arrow, without overlaps.

    Labels are placed in screen space: each starts just beyond its arrow's projected
    tip; overlapping labels are then pushed apart (a few hundred small steps), and a
    label moved away from its tip gets a thin leader line. Labels are never clipped by
    the axes.
    """
    from mpl_toolkits.mplot3d import proj3d

    fig.canvas.draw()  # fixes the axes' position and projection
    renderer = fig.canvas.get_renderer()
    proj = ax.get_proj()
    scale = 72.0 / fig.dpi  # pixels -> points

    def screen(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x2, y2, _ = proj3d.proj_transform(*p, proj)
        return np.array([x2, y2]), ax.transData.transform((x2, y2))

    texts, anchors, centres, sizes, starts = [], [], [], [], []
    for base, tip, text, colour in labels:
        tip_data, tip_px = screen(tip)
        _, base_px = screen(base)
        d = tip_px - base_px
        norm = float(np.hypot(*d))
        d = d / norm if norm > 1e-9 else np.array([0.0, 1.0])
        t = ax.annotate(
            text,
            xy=tuple(tip_data),
            xytext=(0.0, 0.0),
            textcoords="offset points",
            fontsize=8,
            color=colour,
            ha="center",
            va="center",
            annotation_clip=False,
            zorder=10,
        )
        bb = t.get_window_extent(renderer)
        w, h = bb.width + 4.0, bb.height + 2.0
        # just beyond the tip along the arrow: the box edge 4 px past the tip
        reach = 8.0 + 0.5 * (abs(d[0]) * w + abs(d[1]) * h)
        texts.append(t)
        anchors.append(tip_px)
        centres.append(tip_px + reach * d)
        starts.append(tip_px + reach * d)
        sizes.append((w, h))
    if not texts:
        return
    c = np.array(centres)
    wh = np.array(sizes)
    # keep every label inside the projected box of the axis limits (clear of ticks)
    corners = np.array(
        [
            screen(np.array([x, y, z]))[1]
            for x in ax.get_xlim()
            for y in ax.get_ylim()
            for z in ax.get_zlim()
        ]
    )
    lo, hi = corners.min(axis=0) + 0.5 * wh, corners.max(axis=0) - 0.5 * wh
    c = _separate(c, wh, lo, np.maximum(lo, hi))
    for t, anchor, centre, start in zip(texts, anchors, c, starts):
        offset = tuple((centre - anchor) * scale)
        if float(np.hypot(*(centre - start))) <= 6.0:
            t.xyann = offset
            continue
        # moved away from its arrow: redraw with a thin leader line to the tip
        t.remove()
        ax.annotate(
            t.get_text(),
            xy=t.xy,
            xytext=offset,
            textcoords="offset points",
            fontsize=8,
            color=t.get_color(),
            ha="center",
            va="center",
            annotation_clip=False,
            zorder=10,
            arrowprops={"arrowstyle": "-", "lw": 0.5, "color": t.get_color(), "alpha": 0.7},
        )


def _separate(
    c: np.ndarray, wh: np.ndarray, lo: np.ndarray, hi: np.ndarray, steps: int = 300
) -> np.ndarray:
    """Move label boxes (centres ``c``, sizes ``wh``, pixels) apart until none overlap.

    Each step pushes every overlapping pair apart along the axis needing the smaller
    move (half each), vectorised over all pairs, and keeps the boxes within
    ``[lo, hi]``. Stops when nothing overlaps or after ``steps`` steps.
    """
    c = np.array(c, dtype=float)
    n = len(c)
    if n < 2:
        return np.clip(c, lo, hi)
    half = 0.5 * (wh[:, None, :] + wh[None, :, :])
    upper = np.triu(np.ones((n, n), dtype=bool), 1)
    for _ in range(steps):
        c = np.clip(c, lo, hi)
        d = c[:, None, :] - c[None, :, :]  # (n, n, 2)
        gap = np.abs(d) - half  # negative on both axes: overlap
        hit = (gap[..., 0] < 0) & (gap[..., 1] < 0) & upper
        if not hit.any():
            break
        axis = np.where(gap[..., 0] > gap[..., 1], 0, 1)  # the smaller push
        sign = np.where(np.take_along_axis(d, axis[..., None], 2)[..., 0] >= 0, 1.0, -1.0)
        step = 0.5 * -np.take_along_axis(gap, axis[..., None], 2)[..., 0] + 0.5
        push = np.zeros((n, n, 2))
        rows, cols = np.nonzero(hit)
        push[rows, cols, axis[rows, cols]] = (sign * step)[rows, cols]
        c += push.sum(axis=1) - push.sum(axis=0)
    return np.clip(c, lo, hi)

"""Saturation policies side by side: wrench error and direction against demand size."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from thrustalloc.plots._mpl import require_matplotlib

__all__ = ["plot_saturation"]

_STYLE = {"lp": "-", "qp": "--"}
_COLOUR = {"nearest": 0, "direction": 1, "torque_first": 2}


def plot_saturation(
    records: Sequence[Mapping[str, Any]], *, title: str | None = None, reach: float | None = None
) -> Any:
    """Three panels against the demand scale: torque error, force error, direction error.

    Parameters
    ----------
    records : sequence of mapping
        From ``thrustalloc.allocators.saturation.policy_sweep``.
    title : str, optional
        Figure title.
    reach : float, optional
        The largest scale still in reach, drawn as a vertical line.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> from thrustalloc.allocators.saturation import policy_sweep
    >>> from thrustalloc.plots import plot_saturation, require_matplotlib
    >>> config = ta.load_config("paper16")
    >>> C5 = ta.load_demands("paper-table1").wrenches[4]
    >>> records = policy_sweep(config, C5, np.linspace(0.5, 2.0, 4))
    >>> fig = plot_saturation(records, reach=1.0)
    >>> len(fig.axes)  # torque, force and direction errors
    3
    >>> require_matplotlib().close(fig)
    """
    plt = require_matplotlib()
    if not records:
        raise ValueError("plot_saturation: no records")
    cmap = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.8), sharex=True)
    panels = [
        ("torque_error", "torque error |dT|, N·m"),
        ("force_error", "force error |dF|, N"),
        ("angle_deg", "direction error, deg"),
    ]
    keys = sorted(
        {(r["allocator"], r["policy"]) for r in records},
        key=lambda t: (t[0], _COLOUR.get(t[1], 9)),
    )
    for ax, (field, label) in zip(axes, panels):
        for name, policy in keys:
            rows = sorted(
                (r for r in records if r["allocator"] == name and r["policy"] == policy),
                key=lambda r: r["scale"],
            )
            ax.plot(
                [r["scale"] for r in rows],
                [r[field] for r in rows],
                _STYLE.get(name, ":"),
                color=cmap(_COLOUR.get(policy, 3)),
                label=f"{name} {policy}",
                lw=1.6,
            )
        if reach is not None:
            ax.axvline(reach, color="0.5", lw=0.8, ls=":")
        ax.set_xlabel("demand scale k (demand = k C)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig

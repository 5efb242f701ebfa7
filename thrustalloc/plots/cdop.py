"""The CDOP histogram of each subset size (``thrustalloc cdop --plot``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from thrustalloc.cdop_sizes import SizeSummary
from thrustalloc.plots._mpl import require_matplotlib

__all__ = ["plot_cdop_histograms"]


def plot_cdop_histograms(summaries: Sequence[SizeSummary], *, title: str | None = None) -> Any:
    """One panel per subset size: subsets per CDOP bin, with the minimum, median and maximum.

    Parameters
    ----------
    summaries : sequence of SizeSummary
        From :func:`thrustalloc.cdop_sizes.cdop_summary`; sizes with no counted
        subset are left out.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        When no size has a counted subset.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.cdop_sizes import cdop_summary
    >>> fig = plot_cdop_histograms(cdop_summary(ta.load_config("paper16"), [7, 8]))
    >>> len(fig.axes)
    2
    """
    plt = require_matplotlib()
    shown = [s for s in summaries if s.count]
    if not shown:
        raise ValueError("plot_cdop_histograms: no size has a subset to show")
    fig, axes = plt.subplots(len(shown), 1, figsize=(7.0, 1.9 * len(shown) + 0.8), squeeze=False)
    what = "positively spanning" if shown[0].counted == "spanning" else "rank-6"
    for ax, s in zip(axes[:, 0], shown, strict=True):
        edges, counts = s.histogram
        ax.stairs(counts, edges, fill=True, color="C0", alpha=0.7)
        for value, style, label in (
            (s.cdop_min, ":", "min"),
            (s.percentiles[50], "--", "median"),
            (s.cdop_max, ":", "max"),
        ):
            ax.axvline(value, color="0.3", ls=style, lw=0.9)
            ax.annotate(label, (value, 1.0), xycoords=("data", "axes fraction"),
                        fontsize=7, ha="center", va="bottom")  # fmt: skip
        ax.set_ylabel(f"{s.size} thrusters")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(f"CDOP of the {what} subsets (subsets per bin)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig

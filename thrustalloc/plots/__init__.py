"""Matplotlib figures for reviews (needs the ``plot`` extra: ``pip install "thrustalloc[plot]"``).

Importing this package imports matplotlib; ``import thrustalloc`` never does.
"""

from __future__ import annotations

from thrustalloc.plots._mpl import require_matplotlib
from thrustalloc.plots.allocations import (
    FIGURE_FORMATS,
    check_figure_path,
    plot_cdop_error,
    plot_thrusts,
    save_figure,
)
from thrustalloc.plots.layout import plot_layout
from thrustalloc.plots.montecarlo import plot_execution_error
from thrustalloc.plots.saturation import plot_saturation

__all__ = [
    "FIGURE_FORMATS",
    "check_figure_path",
    "plot_cdop_error",
    "plot_execution_error",
    "plot_layout",
    "plot_saturation",
    "plot_thrusts",
    "require_matplotlib",
    "save_figure",
]

"""Matplotlib figures for reviews (needs the ``plot`` extra: ``pip install "thrustalloc[plot]"``).

Importing this package imports matplotlib; ``import thrustalloc`` never does.
"""

from __future__ import annotations

from thrustalloc.plots._mpl import require_matplotlib

__all__ = ["require_matplotlib"]

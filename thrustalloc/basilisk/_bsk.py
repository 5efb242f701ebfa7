"""Basilisk, imported when first needed, and the small conversions every piece shares.

Nothing here imports Basilisk at module level: :func:`require_basilisk` does it on the
first call of a function of :mod:`thrustalloc.basilisk`, never ``import thrustalloc``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from thrustalloc.config import ThrusterConfig

FloatArray = NDArray[np.float64]

#: Nanoseconds per second: Basilisk's clock counts nanoseconds.
NS = 1_000_000_000


def require_basilisk() -> Any:
    """Import and return the ``Basilisk`` package.

    Raises
    ------
    ImportError
        One line saying how to install it, when ``bsk`` is not installed.

    Examples
    --------
    >>> from thrustalloc.basilisk import require_basilisk
    >>> require_basilisk().__name__
    'Basilisk'
    """
    try:
        import Basilisk
    except ImportError:
        raise ImportError(
            "Basilisk is not installed: pip install 'thrustalloc[basilisk]' (installs bsk)"
        ) from None
    return Basilisk


def nanos(seconds: float) -> int:
    """Basilisk time, ns, of a time in seconds."""
    return round(seconds * NS)


def column(values: ArrayLike) -> list[list[float]]:
    """A vector as the column ``[[x], [y], [z]]`` Basilisk's Eigen attributes take."""
    return [[float(v)] for v in np.asarray(values, dtype=float).ravel()]


def check_count(config: ThrusterConfig) -> None:
    """Refuse a layout with more thrusters than Basilisk's messages carry.

    Raises
    ------
    ConfigError
        When ``config.n`` exceeds ``messaging.MAX_EFF_CNT``.
    """
    from Basilisk.architecture import messaging

    if config.n > messaging.MAX_EFF_CNT:
        raise ConfigError(
            f"layout: Basilisk messages carry at most {messaging.MAX_EFF_CNT} thrusters, "
            f"this layout has {config.n}"
        )

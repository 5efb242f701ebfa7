"""The pieces a solver allocator is made of: its stages and its weight vectors.

A :class:`Stage` is one backend of an allocator's fallback chain with the problems
prepared on it (:mod:`thrustalloc.allocators._solved`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.diagnostics import resolve_length
from thrustalloc.errors import OptionError
from thrustalloc.numeric import MAX_RATIO, real_array
from thrustalloc.solvers import Prepared

__all__ = ["Stage", "as_weights", "wrench_weights"]


def wrench_weights(config: ThrusterConfig, length: float | None = None) -> NDArray[np.float64]:
    """Per-row weights ``[1/L, 1/L, 1/L, 1, 1, 1]`` that turn N·m into N.

    ``L`` is ``length`` (m) or, by default, the layout's RMS torque arm
    (``characteristic_length``).
    """
    L = resolve_length(config, length)
    return np.array([1 / L] * 3 + [1.0] * 3)


@dataclass(eq=False)
class Stage:
    """One backend of the chain and the problems prepared on it.

    Attributes
    ----------
    backend : str
        The backend's name.
    problems : tuple of Prepared
        The allocator's problems on it (its main one first).
    reach : callable or None
        The reach check for its answers (on a backend of another family), or None.
    bounds : int
        Version of the limits its problems hold.
    duals : callable or None
        ``duals(demand)``: candidate directions (wrench units) proving a bound on the
        least error of a saturated answer to ``demand`` (from the LP duals of the
        nearest wrench), when the allocator has them.
    fast : bool
        True when the main problem has a fast path of its own (``Prepared.solve_x``).
    """

    backend: str
    problems: tuple[Prepared, ...]
    reach: Any = None
    bounds: int = 0
    duals: Any = None

    def __post_init__(self) -> None:
        self.fast = type(self.problems[0]).solve_x is not Prepared.solve_x

    def reset(self) -> None:
        """Forget the warm starts of every problem of the stage."""
        for p in self.problems:
            p.reset()


def as_weights(values: ArrayLike | None, n: int, what: str) -> NDArray[np.float64]:
    """Validated positive weight vector of length ``n`` (ones when ``values`` is None)."""
    if values is None:
        return np.ones(n)
    w = real_array(values, what, OptionError)
    if w.shape == (n,) and not np.all((w >= 1 / MAX_RATIO) & (w <= MAX_RATIO)):
        raise OptionError(
            f"{what}: expected {n} positive finite numbers in [1e-12, 1e12] (MAX_RATIO), "
            f"found {values!r}"
        )
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise OptionError(f"{what}: expected {n} positive finite numbers, found {values!r}")
    return locked(w)

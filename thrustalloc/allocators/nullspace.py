"""Push-only pseudo-inverse: the minimum-norm solution moved along a positive null vector."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import Allocator, Answer, register
from thrustalloc.allocators.verdict import Check
from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.diagnostics import positive_null_vector, subset_rank

__all__ = ["NullspaceAllocator"]


@register
class NullspaceAllocator(Allocator):
    r"""The classic push-only pseudo-inverse.

    .. math::

        F = D^{+} C + \alpha v, \qquad D v = 0,\ v > 0,
        \qquad \alpha = \max_i \frac{f_{min,i} - (D^{+} C)_i}{v_i}

    The minimum-norm solution is moved along a strictly positive null-space vector
    ``v`` just far enough that every thrust reaches ``f_min``; the wrench is unchanged
    because ``D v = 0``. ``v`` is found once, by an LP (Basilisk's
    forceTorqueThrForceMapping assumes ``v = 1``, i.e. ``D 1 = 0``, and changes the
    wrench silently when that does not hold). Thrusts above ``f_max`` after the shift
    are reported as ``out_of_limits``; when no such ``v`` exists (the thrusters do not
    positively span the wrench space) every call returns ``failed`` and says so.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    """

    name = "nullspace"

    def __init__(self, config: ThrusterConfig) -> None:
        super().__init__(config)
        D = config.D
        self._pinv = np.linalg.pinv(D)
        v = positive_null_vector(D)
        self._v = None if v is None else locked(v)
        self._full_rank = bool(subset_rank(config, np.arange(config.n)[None, :])[0] == 6)

    @property
    def null_vector(self) -> NDArray[np.float64] | None:
        """The strictly positive null-space vector ``v`` (read-only), or None."""
        return self._v

    def _allocate(self, wrench: NDArray[np.float64]) -> Answer:
        v = self._v
        if v is None or not self._full_rank:
            why = (
                "D has rank < 6"
                if not self._full_rank
                else "no strictly positive null-space vector"
            )
            return (
                np.array(self._f_min_now),
                Status.FAILED,
                -1,
                f"{why}: the thrusters cannot make every wrench with push-only thrust; "
                "the command is f_min",
                "",
                "",
            )
        f0 = self._pinv @ wrench
        thrusts = f0 + np.max((self._f_min_now - f0) / v) * v
        check, detail = self._verdict.judge(thrusts, wrench)
        if check is Check.MET:
            return thrusts, Status.OPTIMAL, -1, "", "", ""
        if check is Check.OUT_OF_LIMITS:
            return thrusts, Status.OUT_OF_LIMITS, -1, detail, "", ""
        if check is Check.NOT_FINITE:
            detail = f"the pseudo-inverse overflows ({detail})"
        return (
            np.array(self._f_min_now),
            Status.FAILED,
            -1,
            f"{detail}; the command is f_min",
            "",
            "",
        )

"""Push-only pseudo-inverse: the minimum-norm solution moved along a positive null vector."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import Allocator, register
from thrustalloc.allocators.batch import FAILED, OPTIMAL, OUT_OF_LIMITS, within_limits
from thrustalloc.config import ThrusterConfig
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
        self.null_vector = positive_null_vector(D)
        self._full_rank = bool(subset_rank(config, np.arange(config.n)[None, :])[0] == 6)
        self._f_min = np.array(config.f_min)

    def _allocate(
        self, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        f0 = self._pinv @ wrench
        v = self.null_vector
        if v is None or not self._full_rank:
            why = (
                "D has rank < 6"
                if not self._full_rank
                else "no strictly positive null-space vector"
            )
            return (
                f0,
                Status.FAILED,
                -1,
                (f"{why}: the thrusters cannot make every wrench with push-only thrust"),
            )
        thrusts = f0 + np.max((self._f_min - f0) / v) * v
        message = self._limit_message(thrusts)
        if message:
            return thrusts, Status.OUT_OF_LIMITS, -1, message
        return thrusts, Status.OPTIMAL, -1, ""

    def _allocate_batch(
        self, wrenches: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.int64], dict[int, str]]:
        k = len(wrenches)
        f0 = np.dot(self._pinv, wrenches.T)  # (n, k): every step runs along the long axis
        v = self.null_vector
        if v is None or not self._full_rank:
            message = self._allocate(wrenches[0])[3] if k else ""
            failed = np.full(k, FAILED, np.int8)
            return f0.T, failed, np.full(k, -1), dict.fromkeys(range(k), message)
        shift = np.max((self._f_min[:, None] - f0) / v[:, None], axis=0)
        f0 += shift * v[:, None]
        thrusts = f0.T
        codes = np.where(within_limits(self, thrusts), OPTIMAL, OUT_OF_LIMITS).astype(np.int8)
        return thrusts, codes, np.full(k, -1), {}

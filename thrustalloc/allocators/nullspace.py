"""Push-only pseudo-inverse: the minimum-norm solution moved along a positive null vector."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import Allocator, Answer, register
from thrustalloc.allocators.batch import BatchRows
from thrustalloc.allocators.products import rows_times
from thrustalloc.allocators.rows import closed_form_rows
from thrustalloc.allocators.verdict import Check
from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.diagnostics import subset_rank
from thrustalloc.spanning import positive_null_vector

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

    With ``set_limits``, thrust is shifted to the current ``f_min``; a thruster
    whose limits are equal (off at 0 N, or stuck on) is held at that thrust and the
    others make the rest, with a positive null vector of their own columns (found by
    an LP once per set of fixed thrusters and kept).

    Parameters
    ----------
    config : ThrusterConfig
        The layout.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> nullspace = ta.allocator("nullspace", ta.load_config("paper16"))
    >>> result = nullspace.allocate([0, 0, 0, 0.01, 0, 0])
    >>> result.status.value, bool(result.thrusts.min() >= 0)
    ('optimal', True)
    """

    name = "nullspace"

    def __init__(self, config: ThrusterConfig) -> None:
        super().__init__(config)
        D = config.D
        self._pinv = np.linalg.pinv(D)
        v = positive_null_vector(D)
        self._v = None if v is None else locked(v)
        self._full_rank = bool(subset_rank(config, np.arange(config.n)[None, :])[0] == 6)
        self._base = (self._pinv, self._v, self._full_rank)
        self._maps: dict[bytes, tuple[Any, Any, bool]] = {}
        self._t0: NDArray[np.float64] | None = None  # fixed thrusts less their share
        self._shift_min = self._f_min_now
        self._limits_changed()

    def _limits_changed(self) -> None:
        if "_base" not in self.__dict__:  # during the base class's set-up
            return
        fixed = self._fixed
        self._shift_min = self._f_min_now
        if not self._any_fixed:
            self._pinv, self._v, self._full_rank = self._base
            self._t0 = None
            return
        key = fixed.tobytes()
        entry = self._maps.get(key)
        if entry is None:
            entry = self._fixed_map(np.flatnonzero(~fixed))
            if len(self._maps) >= 64:
                self._maps.clear()
            self._maps[key] = entry
        self._pinv, self._v, self._full_rank = entry
        f_fix = np.where(fixed, self._f_min_now, 0.0)
        self._t0 = f_fix - self._pinv @ (self._config.D @ f_fix)
        shift_min = np.array(self._f_min_now)
        shift_min[fixed] = -np.inf  # a fixed thruster does not limit the shift
        self._shift_min = shift_min

    def _fixed_map(self, free: NDArray[np.intp]) -> tuple[Any, Any, bool]:
        """Pseudo-inverse, null vector (zero at fixed thrusters) and rank of ``free``."""
        config = self._config
        n = config.n
        pinv = np.zeros((n, 6))
        v = None
        full = False
        if free.size:
            D = config.D[:, free]
            pinv[free] = np.linalg.pinv(D)
            full = bool(subset_rank(config, free[None, :])[0] == 6)
            v_free = positive_null_vector(D)
            if v_free is not None:
                full_v = np.zeros(n)
                full_v[free] = v_free
                v = locked(full_v)
        return pinv, v, full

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
        if self._t0 is None:
            thrusts = f0 + np.max((self._f_min_now - f0) / v) * v
        else:
            f0 += self._t0
            with np.errstate(divide="ignore", invalid="ignore"):
                thrusts = f0 + _shift((self._shift_min - f0) / v) * v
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

    def _allocate_batch(self, wrenches: NDArray[np.float64]) -> BatchRows:
        v = self._v
        if v is None or not self._full_rank or self._t0 is not None:
            return super()._allocate_batch(wrenches)  # no answer, or thrusters held fixed
        from thrustalloc.allocators._rows_kernel import null_shift  # numba

        with np.errstate(all="ignore"):
            f0 = rows_times(wrenches, self._pinv)
            null_shift(f0, self._f_min_now, v)  # each row moved along v, in place
        return closed_form_rows(self._verdict, wrenches, f0, self._huge, self._answer_rows)


def _shift(ratios: NDArray[np.float64]) -> float:
    """Largest finite ratio (fixed thrusters give -inf or NaN); 0 when there is none."""
    finite = ratios[np.isfinite(ratios)]
    return float(finite.max()) if finite.size else 0.0

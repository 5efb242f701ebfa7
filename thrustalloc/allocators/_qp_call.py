"""qp's control-loop call: the box-QP kernel with the verdict's own tests, from allocate().

:class:`BoxCall` is the part of :class:`~thrustalloc.allocators.qp.QpAllocator` that
lets ``allocate()`` make the compiled call of :mod:`thrustalloc.allocators._qp_kernel`
itself (``Allocator._hot``) while the limits in force are the ones the call holds, and
reads the call's verdict when it does not settle a demand alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import Answer
from thrustalloc.allocators.certificate import not_nearest

__all__ = ["UNPROVEN", "BoxCall"]

_OPTIMAL = Status.OPTIMAL

#: The verdict of a call whose box QP the kernel did not prove (the chain answers).
UNPROVEN = 4


class BoxCall:
    """The compiled box-QP call's part of ``qp`` (a mixin of ``QpAllocator``).

    It reads the allocator's ``_call``, ``_K``, ``_F``, ``_I``, ``_OR`` (the call's
    arrays), ``_out``, ``_R``, ``_backend0``, ``_verdict``, ``_met_for``, ``_stages``,
    ``_bounds_version``, ``_rate``, ``_any_fixed``, ``saturation`` and
    ``_through_chain``.
    """

    _call: Any
    _K: NDArray[np.float64]
    _F: Any
    _I: Any
    _OR: NDArray[np.float64]
    _out: NDArray[np.float64]
    _R: NDArray[np.float64]
    _backend0: str
    _verdict: Any
    _met_for: Any
    _stages: Any
    _bounds_version: int
    _rate: Any
    _any_fixed: bool
    _cert: tuple[float, float]
    _through_chain: Any
    saturation: str

    def _hot_call(
        self,
        w: NDArray[np.float64],
        out: NDArray[np.float64],  # noqa: ARG002 - it is self._out, a view of self._OR
    ) -> tuple[int, int]:
        """The compiled call for ``allocate()``: ``(verdict, iterations)``, answer in ``out``."""
        code = self._call(self._K, self._F, self._I, w, self._OR)
        return (UNPROVEN if code < 0 else code), int(self._R[3])

    def _arm(self) -> None:
        """Let ``allocate()`` make the compiled call itself while these limits are in force.

        Once the problem and the call's constants hold the limits in force, with no rate
        window (per-call steps) and no fixed thruster (snapped to its value after the
        call); a change of limits disarms it.
        """
        if (
            self._F is not None
            and self._rate is None
            and not self._any_fixed
            and self._stages[0].bounds == self._bounds_version
            and self._met_for is self._verdict
        ):
            d = self.__dict__
            d["_hot"], d["_hot_out"], d["_hot_backend"] = self._hot_call, self._out, self._backend0

    def _limits_changed(self) -> None:
        super()._limits_changed()  # type: ignore[misc]
        self.__dict__["_hot"] = None  # until the problem and the constants hold them

    def _after_hot(self, wrench: NDArray[np.float64], verdict: int, its: int) -> Answer:
        """The answer from the compiled call's ``verdict`` (its thrusts in ``self._out``)."""
        out, R = self._out, self._R
        if verdict == 1:
            return out, _OPTIMAL, its, "", self._backend0, ""
        if verdict == UNPROVEN or self.saturation != "nearest":  # the chain, or the policy
            return self._through_chain(wrench, False)
        if verdict == 2:  # in limits, missed, certified out of reach and the nearest
            self._cert = (float(R[0]), float(R[1]))
            message = f"demand outside the attainable set: weighted wrench error {R[2]:.6g} N"
            return out, Status.SATURATED, its, message, self._backend0, ""
        if verdict == 3:  # not the nearest answer: the next backend
            why = not_nearest(float(R[2]), float(R[0]))
            return self._through_chain(wrench, False, (None, False, its, why))
        return self._through_chain(wrench, False, (out, False, its, ""))

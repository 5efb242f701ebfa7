"""lp's control-loop call: the compiled chain with the verdict's own tests.

:class:`ChainCall` is the part of :class:`~thrustalloc.allocators.lp.LpAllocator` that
gives the simplex's one-call chain (``thrustalloc.solvers.ElasticChain``) the verdict's
tests for the limits in force, lets ``allocate()`` make that call itself
(``Allocator._hot``) while they stay in force, and reads the call's verdict when it
does not settle a demand alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import Answer
from thrustalloc.allocators.certificate import SATURATED_RTOL, not_nearest
from thrustalloc.allocators.verdict import CERT_RTOL

__all__ = ["ILL_CONDITIONED", "ON_THE_BOUNDARY", "TIGHT_RESIDUAL", "ChainCall"]

_OPTIMAL = Status.OPTIMAL

#: The compiled path takes a least-fuel vertex as exact when it meets the demand to this
#: fraction of the verdict's tolerance; otherwise the basis is ill-conditioned and the
#: next backend of the chain answers.
TIGHT_RESIDUAL = 1e-4
ILL_CONDITIONED = "ill-conditioned basis: wrench residual above round-off"
ON_THE_BOUNDARY = (
    "on the attainable boundary: the least wrench error is round-off, so the least fuel "
    "is that of the exact LP"
)


class ChainCall:
    """The compiled chain's part of ``lp`` (a mixin of ``LpAllocator``).

    It reads the allocator's ``_chain0`` (the chain, or None), ``_out`` (its answer
    buffer), ``_backend0``, ``_verdict``, ``_stages`` and ``_through_chain``.
    """

    _chain0: Any
    _checked: Any
    _out: NDArray[np.float64]
    _backend0: str
    _hot_call: Any
    _bounds_call: Any
    _verdict: Any
    _stages: Any
    _bounds_version: int
    _rate: Any
    _any_fixed: bool
    _f_ref: float
    _wv: NDArray[np.float64]
    _cert: tuple[float, float]
    _through_chain: Any
    _error_note: Any
    saturation: str

    def _install_check(self) -> None:
        """Give the compiled chain the verdict's own tests (limits in force, tolerances)."""
        v = self._verdict
        if self._checked is not None:  # new limits: the bounds alone, in place
            self._chain0.set_check_bounds(v.lo, v.hi, v.f_min, v.f_max)
            self._checked = v
            return
        # the compiled met test is held to a tighter residual than the verdict: an exact
        # vertex meets the demand to round-off, and a basis that misses it by more is
        # ill-conditioned (its fuel can lie below the true least fuel): HiGHS answers then
        tight = v.tol * TIGHT_RESIDUAL
        near = (SATURATED_RTOL, SATURATED_RTOL * self._f_ref)  # the certificate's tolerance
        self._chain0.set_check(v.lo, v.hi, v.D, tight, v.f_min, v.f_max, CERT_RTOL, self._wv, near)
        self._checked = v

    def _arm(self) -> None:
        """Let ``allocate()`` make the compiled call itself while these limits are in force.

        Once the problems and the compiled check hold the limits in force, and no rate
        window asks for per-call steps (the call puts fixed thrusters at their value
        itself); a change of limits disarms it.
        """
        if (
            self._rate is None
            and self._stages[0].bounds == self._bounds_version
            and self._checked is self._verdict
        ):
            self.__dict__["_hot"] = self._hot_call

    def _limits_changed(self) -> None:
        super()._limits_changed()  # type: ignore[misc]
        self.__dict__["_hot"] = None  # until the problems and the check hold them
        chain = self.__dict__.get("_chain0")
        if chain is None or self._checked is None or len(self._stages[0].problems) != 3:
            return  # the problems take the limits when next solved (SolvedAllocator._sync)
        # the chain's three problems and its check at once, in one compiled call: the
        # same bounds as _sync and _install_check would give them at the next call
        v = self._verdict
        self._bounds_call(v.f_min, v.f_max, v.lo, v.hi)  # locked arrays and their band
        self._stages[0].bounds = self._bounds_version
        self.__dict__["_checked"] = v
        self._arm()

    def _after_hot(self, wrench: NDArray[np.float64], verdict: int, its: int) -> Answer:
        """The answer from the compiled call's ``verdict`` (its thrusts in ``self._out``)."""
        chain, out = self._chain0, self._out
        if verdict == 1:
            return out, _OPTIMAL, its, "", self._backend0, ""
        if self.saturation != "nearest":  # out of reach: the policy, phase by phase
            return self._through_chain(wrench, False)
        phase, code, e_star = chain.results
        if verdict >= 2:  # in limits, missed, certified out of reach
            bound, error = chain.certificate
            if verdict == 3:  # but not the nearest answer: the next backend
                why = f"{self._backend0}: {not_nearest(error, bound)}"
                return self._through_chain(wrench, False, (None, False, its, why))
            self._cert = (bound, error - bound)
            message = f"demand outside the attainable set: {self._error_note(e_star)}"
            return out, Status.SATURATED, its, message, self._backend0, ""
        if code != 0:  # not settled by the kernel: the chain, phase by phase
            return self._through_chain(wrench, False)
        if self._verdict.met(out, wrench):  # met, but not as an exact vertex is
            why = ILL_CONDITIONED if phase == 0 else ON_THE_BOUNDARY
            return self._through_chain(wrench, False, (None, phase == 0, its, why))
        note = "" if phase == 0 else self._error_note(e_star)
        return self._through_chain(wrench, False, (out, phase == 0, its, note))

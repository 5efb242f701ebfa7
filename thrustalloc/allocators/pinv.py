"""The paper's allocator: the Moore-Penrose pseudo-inverse (Yue & Duan 2011)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import Allocator, register
from thrustalloc.allocators.batch import FAILED, OPTIMAL, OUT_OF_LIMITS, within_limits
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import positive_span, smallest_cdop_subset, subset_rank
from thrustalloc.errors import OptionError

__all__ = ["PinvAllocator"]


@register
class PinvAllocator(Allocator):
    r"""Minimum-norm thrusts from the pseudo-inverse of ``D_S``.

    .. math:: F_S = D_S^{+} C, \qquad F_i = 0 \text{ for } i \notin S

    The pseudo-inverse ignores the thrust limits: it commands negative thrust and thrust
    above ``f_max`` whenever the minimum-norm solution has them. Nothing is clipped;
    such an answer has status ``out_of_limits`` and a message naming each thrust that
    breaks a limit.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    subset : sequence of str or int, optional
        Thrusters taking part (names or indices). Default: all.
    subset_size : int, optional
        Instead of ``subset``: use the full-rank subset of this many thrusters with the
        smallest CDOP (the paper uses 7); ties go to the lexicographically first set of
        indices.
    """

    name = "pinv"

    def __init__(
        self,
        config: ThrusterConfig,
        *,
        subset: Sequence[str | int] | None = None,
        subset_size: int | None = None,
    ) -> None:
        super().__init__(config)
        if subset is not None and subset_size is not None:
            raise OptionError("pinv: give subset or subset_size, not both")
        self.subset = None if subset is None else tuple(subset)
        self.subset_size = subset_size
        if subset_size is not None:
            idx = smallest_cdop_subset(config, int(subset_size))
            if not positive_span(config, idx):
                names = ", ".join(config.names[i] for i in np.sort(idx))
                warnings.warn(
                    f"pinv: the chosen {len(idx)} thrusters ({names}) do not positively span "
                    "R^6: push-only thrusters cannot make every wrench near zero",
                    UserWarning,
                    stacklevel=2,
                )
        elif subset is not None:
            idx = config.index(subset)
        else:
            idx = np.arange(config.n)
        self.indices: NDArray[np.intp] = np.sort(idx)
        D_S = config.D[:, self.indices]
        self.rank = int(subset_rank(config, self.indices[None, :])[0])
        if self.rank < 6:
            warnings.warn(
                f"pinv: the {len(self.indices)} thrusters used give D rank {self.rank} < 6; "
                "demands outside its range are not reproduced",
                stacklevel=2,
            )
        # full-length map wrench -> thrusts, zero rows for unused thrusters
        self._map = np.zeros((config.n, 6))
        self._map[self.indices] = np.linalg.pinv(D_S)
        self._resid_tol = 1e-9 * float(np.linalg.norm(config.D, 2) * config.f_max.max())

    def _allocate(
        self, wrench: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], Status, int, str]:
        thrusts = self._map @ wrench
        message = self._limit_message(thrusts)
        if message:
            return thrusts, Status.OUT_OF_LIMITS, -1, message
        if self.rank < 6:
            err = float(np.linalg.norm(self.config.D @ thrusts - wrench))
            if err > self._resid_tol:
                return (
                    thrusts,
                    Status.FAILED,
                    -1,
                    (
                        f"D of the thrusters used has rank {self.rank} < 6: "
                        f"wrench error {err:.3g} (least-squares answer)"
                    ),
                )
        return thrusts, Status.OPTIMAL, -1, ""

    def _allocate_batch(
        self, wrenches: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.int64], dict[int, str]]:
        thrusts = np.dot(self._map, wrenches.T).T  # (k, n), BLAS on the long axis
        codes = np.where(within_limits(self, thrusts), OPTIMAL, OUT_OF_LIMITS).astype(np.int8)
        messages: dict[int, str] = {}
        if self.rank < 6:
            err = np.linalg.norm(thrusts @ self.config.D.T - wrenches, axis=1)
            missed = (codes == OPTIMAL) & (err > self._resid_tol)
            codes[missed] = FAILED
            for i in np.flatnonzero(missed):
                messages[int(i)] = (
                    f"D of the thrusters used has rank {self.rank} < 6: "
                    f"wrench error {err[i]:.3g} (least-squares answer)"
                )
        return thrusts, codes, np.full(len(wrenches), -1), messages

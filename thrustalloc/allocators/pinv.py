"""The paper's allocator: the Moore-Penrose pseudo-inverse (Yue & Duan 2011)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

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
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.spanning import positive_span
from thrustalloc.subset_search import smallest_cdop_subset

__all__ = ["PinvAllocator"]


@register
class PinvAllocator(Allocator):
    r"""Minimum-norm thrusts from the pseudo-inverse of ``D_S``.

    .. math:: F_S = D_S^{+} C, \qquad F_i = 0 \text{ for } i \notin S

    The pseudo-inverse ignores the thrust limits: it commands negative thrust and thrust
    above ``f_max`` whenever the minimum-norm solution has them. Nothing is clipped;
    such an answer has status ``out_of_limits`` and a message naming each thrust that
    breaks a limit.

    A thruster whose limits are equal (``set_limits`` with ``f_min = f_max``: off
    at 0 N, or stuck on) is held at that thrust and the others make the rest,
    ``F_S = D_S^+ (C - D_fix F_fix)``, as :func:`~thrustalloc.failed_allocator` does;
    with ``subset_size`` the subset is chosen again among the other thrusters. The map
    is computed once per set of fixed thrusters and kept.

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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> pinv = ta.allocator("pinv", ta.load_config("paper16"))
    >>> result = pinv.allocate([0, 0, 0, 0.01, 0, 0])
    >>> result.status.value  # the least-norm answer pulls on two thrusters
    'out_of_limits'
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
        self._indices = locked(np.sort(idx), np.intp)
        D_S = config.D[:, self._indices]
        self._rank = int(subset_rank(config, self._indices[None, :])[0])
        if self._rank < 6:
            warnings.warn(
                f"pinv: the {len(self._indices)} thrusters used give D rank {self._rank} < 6; "
                "demands outside its range are not reproduced",
                stacklevel=2,
            )
        # full-length map wrench -> thrusts, zero rows for unused thrusters
        self._map = np.zeros((config.n, 6))
        self._map[self._indices] = np.linalg.pinv(D_S)
        self._base = (self._map, self._indices, self._rank)
        self._maps: dict[bytes, tuple[NDArray[np.float64], NDArray[np.intp], int]] = {}
        self._t0: NDArray[np.float64] | None = None  # fixed thrusts less their share
        self._limits_changed()

    def _limits_changed(self) -> None:
        if "_base" not in self.__dict__:  # during the base class's set-up
            return
        fixed = self._fixed
        if not self._any_fixed:
            self._map, self._indices, self._rank = self._base
            self._t0 = None
            return
        key = fixed.tobytes()
        entry = self._maps.get(key)
        if entry is None:
            entry = self._fixed_map(fixed)
            if len(self._maps) >= 64:
                self._maps.clear()
            self._maps[key] = entry
        self._map, self._indices, self._rank = entry
        f_fix = np.where(fixed, self._f_min_now, 0.0)
        self._t0 = f_fix - self._map @ (self._config.D @ f_fix)

    def _fixed_map(
        self, fixed: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float64], NDArray[np.intp], int]:
        """Map, thrusters used and rank with the ``fixed`` thrusters held."""
        config = self._config
        if self.subset_size is not None:
            free = np.flatnonzero(~fixed)
            size = min(int(self.subset_size), free.size)
            try:
                idx = free[smallest_cdop_subset(config.subset(free.tolist()), size)]
            except ConfigError:  # no full-rank subset left: all that are free
                idx = free
        else:
            used = self._base[1]
            idx = used[~fixed[used]]
        idx = np.sort(idx)
        out = np.zeros((config.n, 6))
        rank = 0
        if idx.size:
            out[idx] = np.linalg.pinv(config.D[:, idx])
            rank = int(subset_rank(config, idx[None, :])[0])
        return out, locked(idx, np.intp), rank

    @property
    def indices(self) -> NDArray[np.intp]:
        """Indices of the thrusters used (sorted, read-only)."""
        return self._indices

    @property
    def rank(self) -> int:
        """Rank of ``D`` over the thrusters used."""
        return self._rank

    def _allocate(self, wrench: NDArray[np.float64]) -> Answer:
        thrusts = self._map @ wrench
        if self._t0 is not None:
            thrusts += self._t0
        check, detail = self._verdict.judge(thrusts, wrench)
        if check is Check.MET:
            return thrusts, Status.OPTIMAL, -1, "", "", ""
        if check is Check.NOT_FINITE:
            return (
                np.array(self._f_min_now),
                Status.FAILED,
                -1,
                f"the pseudo-inverse overflows ({detail}); the command is f_min",
                "",
                "",
            )
        message = self._limit_message(thrusts)
        if message:
            return thrusts, Status.OUT_OF_LIMITS, -1, message, "", ""
        err = float(np.linalg.norm(self._config.D @ thrusts - wrench))
        why = (
            f"D of the thrusters used has rank {self.rank} < 6"
            if self.rank < 6
            else "the pseudo-inverse misses the demand"
        )
        return (
            thrusts,
            Status.FAILED,
            -1,
            f"{why}: wrench error {err:.3g} (least-squares answer)",
            "",
            "",
        )

    def _allocate_batch(self, wrenches: NDArray[np.float64]) -> BatchRows:
        with np.errstate(all="ignore"):
            thrusts = rows_times(wrenches, self._map)
            if self._t0 is not None:  # thrusters held fixed: their thrust, the rest shared
                thrusts += self._t0
        return closed_form_rows(self._verdict, wrenches, thrusts, self._huge, self._answer_rows)

"""What :func:`~thrustalloc.compare` gives: records, summaries, the comparison.

A :class:`CompareRecord` is one allocator's answer to one demand (or the record of a
call that gave none), an :class:`AllocatorSummary` one allocator over all demands,
and a :class:`Comparison` all of them with the layout and demands they refer to.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation, Status
from thrustalloc.config import ThrusterConfig
from thrustalloc.demands import Demands
from thrustalloc.errors import OptionError
from thrustalloc.failures import FailedLayout

__all__ = ["AllocatorSummary", "CompareRecord", "Comparison"]

FloatArray = NDArray[np.float64]

NAN = float("nan")


@dataclass(frozen=True, eq=False)
class CompareRecord:
    """One allocator's answer to one demand.

    Attributes
    ----------
    demand : str
        Demand name.
    allocator : str
        Registered allocator name.
    backend : str
        Solver backend, ``""`` for closed-form allocators.
    status : Status
        The allocation's status; ``failed`` also when the allocator could not be built.
    thrusts : ndarray, shape (n,)
        Thrust of every thruster of the full layout, N (NaN when there is no answer).
    requested : ndarray, shape (6,)
        The demanded wrench.
    fuel : float
        Sum of thrusts, N.
    thrust_min, thrust_max : float
        Lowest and highest commanded thrust, N.
    f_min, f_max : ndarray, shape (n,)
        The thrust limits of each thruster, N.
    n_active : int
        Number of active thrusters.
    active : tuple of int
        Active thrusters (0-based indices, config order).
    cdop : float
        CDOP of the active set (:attr:`Allocation.cdop`).
    residual_torque, residual_force : float
        Norms of the torque (N·m) and force (N) parts of ``achieved - requested``.
    solve_time_us : float
        Wall-clock time of the ``allocate()`` call, µs.
    message : str
        Why the status is what it is.
    allocation : Allocation or None
        The full answer; None when the allocator could not be built or raised.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> record = ta.compare(config, [[0, 0, 0, 0.01, 0, 0]], "lp").records[0]
    >>> record.allocator, record.status.value, record.fuel, record.n_active
    ('lp', 'optimal', 0.01, 2)
    """

    demand: str
    allocator: str
    backend: str
    status: Status
    thrusts: FloatArray
    requested: FloatArray
    fuel: float
    thrust_min: float
    thrust_max: float
    f_min: FloatArray
    f_max: FloatArray
    n_active: int
    active: tuple[int, ...]
    cdop: float
    residual_torque: float
    residual_force: float
    solve_time_us: float
    message: str
    allocation: Allocation | None = None

    @property
    def valid(self) -> bool:
        """True for an executable answer (status optimal or saturated)."""
        return self.status in (Status.OPTIMAL, Status.SATURATED)

    @property
    def answered(self) -> bool:
        """True if the record carries an answer to show: status is not ``failed``.

        A ``failed`` allocation may still hold the thrusts its method reached; they are
        no answer, so tables show no numbers, JSON has null and figures draw nothing.
        """
        return self.allocation is not None and self.status is not Status.FAILED

    @classmethod
    def from_allocation(cls, demand: str, a: Allocation) -> CompareRecord:
        """The record of an allocation (its ``config`` supplies the limits)."""
        return cls(
            demand=demand,
            allocator=a.allocator,
            backend=a.backend,
            status=a.status,
            thrusts=a.thrusts,
            requested=a.requested,
            fuel=a.fuel,
            thrust_min=float(a.thrusts.min()),
            thrust_max=float(a.thrusts.max()),
            f_min=a.config.f_min,
            f_max=a.config.f_max,
            n_active=len(a.active),
            active=a.active,
            cdop=a.cdop,
            residual_torque=a.residual_torque,
            residual_force=a.residual_force,
            solve_time_us=a.solve_time * 1e6,
            message=a.message,
            allocation=a,
        )

    @classmethod
    def failed(
        cls,
        demand: str,
        allocator: str,
        backend: str,
        config: ThrusterConfig,
        requested: ArrayLike,
        message: str,
    ) -> CompareRecord:
        """The record of a call that produced no allocation at all."""
        thrusts = np.full(config.n, NAN)
        thrusts.setflags(write=False)
        req = np.array(requested, dtype=float)
        req.setflags(write=False)
        return cls(
            demand=demand,
            allocator=allocator,
            backend=backend,
            status=Status.FAILED,
            thrusts=thrusts,
            requested=req,
            fuel=NAN,
            thrust_min=NAN,
            thrust_max=NAN,
            f_min=config.f_min,
            f_max=config.f_max,
            n_active=0,
            active=(),
            cdop=NAN,
            residual_torque=NAN,
            residual_force=NAN,
            solve_time_us=NAN,
            message=message,
            allocation=None,
        )


@dataclass(frozen=True)
class AllocatorSummary:
    """One allocator over all demands.

    Attributes
    ----------
    allocator, backend : str
        Allocator name and its backend (``""`` if none).
    demands : int
        Number of demands.
    valid : int
        Number of executable answers (optimal or saturated).
    fuel : float
        Total fuel of the valid answers, N (NaN when none is valid).
    worst_residual_torque, worst_residual_force : float
        Largest torque (N·m) and force (N) residual norm among the valid answers
        (NaN when none is valid).
    median_time_us : float
        Median ``allocate()`` time over the calls that returned, µs.
    notes : tuple of str
        Errors and warnings raised while building the allocator.
    """

    allocator: str
    backend: str
    demands: int
    valid: int
    fuel: float
    worst_residual_torque: float
    worst_residual_force: float
    median_time_us: float
    notes: tuple[str, ...] = ()

    @classmethod
    def of(
        cls, allocator: str, backend: str, records: Sequence[CompareRecord], notes: Sequence[str]
    ) -> AllocatorSummary:
        """Summarise the records of one allocator."""
        valid = [r for r in records if r.valid]
        times = [r.solve_time_us for r in records if not math.isnan(r.solve_time_us)]
        return cls(
            allocator=allocator,
            backend=backend,
            demands=len(records),
            valid=len(valid),
            fuel=float(sum(r.fuel for r in valid)) if valid else NAN,
            worst_residual_torque=max((r.residual_torque for r in valid), default=NAN),
            worst_residual_force=max((r.residual_force for r in valid), default=NAN),
            median_time_us=float(statistics.median(times)) if times else NAN,
            notes=tuple(notes),
        )


@dataclass(frozen=True, eq=False)
class Comparison:
    """The result of :func:`compare`.

    Attributes
    ----------
    config : ThrusterConfig
        The full layout every record refers to.
    demands : Demands
        The demands, in order.
    allocators : tuple of str
        The allocators compared, in order.
    records : tuple of CompareRecord
        One per demand and allocator, demand-major (all allocators of the first
        demand, then the second, ...).
    summaries : tuple of AllocatorSummary
        One per allocator, in ``allocators`` order.
    failures : FailedLayout
        The failed-off and stuck-on thrusters (``failures.any`` is False for none).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> comparison = ta.compare(config, [[0, 0, 0, 0.01, 0, 0]], ["lp", "qp"])
    >>> comparison.allocators
    ('lp', 'qp')
    >>> [r.status.value for r in comparison.records]
    ['optimal', 'optimal']
    """

    config: ThrusterConfig
    demands: Demands
    allocators: tuple[str, ...]
    records: tuple[CompareRecord, ...]
    summaries: tuple[AllocatorSummary, ...]
    failures: FailedLayout

    def record(self, demand: str, allocator: str) -> CompareRecord:
        """The record of one demand and allocator.

        Raises
        ------
        OptionError
            When no record has that demand and allocator.
        """
        for r in self.records:
            if r.demand == demand and r.allocator == allocator:
                return r
        raise OptionError(
            f"no record for demand {demand!r} and allocator {allocator!r}; demands: "
            f"{', '.join(self.demands.names)}; allocators: {', '.join(self.allocators)}"
        )

    def by_allocator(self, allocator: str) -> list[CompareRecord]:
        """Records of one allocator, in demand order."""
        return [r for r in self.records if r.allocator == allocator]

    def by_demand(self, demand: str) -> list[CompareRecord]:
        """Records of one demand, in allocator order."""
        return [r for r in self.records if r.demand == demand]

    def summary(self, allocator: str) -> AllocatorSummary:
        """The summary of one allocator."""
        for s in self.summaries:
            if s.allocator == allocator:
                return s
        raise OptionError(
            f"allocator {allocator!r} was not compared; compared: {', '.join(self.allocators)}"
        )

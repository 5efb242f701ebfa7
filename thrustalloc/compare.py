"""Allocators side by side on the same demands: :func:`compare`.

Every allocator is built once for the layout and then called for each demand, as a
control loop would call it. Each call gives one :class:`CompareRecord`: status, thrusts,
fuel, lowest and highest thrust against the limits, the active thrusters and their
CDOP, the torque and force residuals and the solve time. Each allocator gets an
:class:`AllocatorSummary` over all demands.

An allocator that cannot be built for the layout (its constructor raises an error of
this project, e.g. no usable thruster set once some have failed) does not stop the
comparison: each of its records has status ``failed``, no thrusts, and the error as its
message, and the error is also kept in the summary's ``notes``. Warnings raised while
building an allocator go to ``notes`` too. Mistakes that can be seen before building
anything (an unknown allocator, backend or option name, options for an allocator not
compared) raise at once.
"""

from __future__ import annotations

import math
import statistics
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation, Status
from thrustalloc.allocators.base import Allocator, available_allocators, get_allocator_class
from thrustalloc.allocators.failed import FailedAllocator
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.failures import FailedLayout, apply_failures
from thrustalloc.files import Demands

__all__ = ["AllocatorSummary", "CompareRecord", "Comparison", "compare"]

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


# ---------------------------------------------------------------------- set-up
def _allocator_names(allocators: Iterable[str] | str | None) -> tuple[str, ...]:
    if allocators is None:
        names = tuple(available_allocators())
    elif isinstance(allocators, str):
        names = (allocators,)
    else:
        names = tuple(allocators)
    if not names:
        raise OptionError(f"no allocator given; available: {', '.join(available_allocators())}")
    seen: set[str] = set()
    for name in names:
        get_allocator_class(name)  # unknown name -> OptionError listing the valid ones
        if name in seen:
            raise OptionError(f"allocator {name!r} given twice")
        seen.add(name)
    return names


def _options_for(
    names: Sequence[str],
    backend: str | None,
    options: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, dict[str, Any]]:
    options = dict(options or {})
    extra = [k for k in options if k not in names]
    if extra:
        raise OptionError(
            f"options given for {', '.join(map(repr, extra))}, which is not compared; "
            f"compared: {', '.join(names)}"
        )
    if backend is not None:
        from thrustalloc.solvers import get_backend

        get_backend(backend)  # unknown or missing -> BackendNotFound naming the valid ones
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        cls = get_allocator_class(name)
        opts = dict(options.get(name, {}))
        valid = cls.option_names()
        unknown = [k for k in opts if k not in valid]
        if unknown:
            raise TypeError(
                f"{name}: unknown option {unknown[0]!r}; its options are: "
                f"{', '.join(valid) if valid else '(none)'}"
            )
        if backend is not None and "backend" in valid:
            opts.setdefault("backend", backend)
        out[name] = opts
    return out


def _build(
    name: str, layout: FailedLayout, opts: Mapping[str, Any]
) -> tuple[Allocator | None, list[str]]:
    """Build one allocator; return it (or None) and the notes raised while building."""
    notes: list[str] = []
    cls = get_allocator_class(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            inner = cls(layout.full, **opts)
        except (ThrustAllocError, np.linalg.LinAlgError) as exc:
            built: Allocator | None = None
            notes.append(f"could not be built: {exc}")
        else:  # failures are limits of the allocator built for the full layout
            built = FailedAllocator.from_full(layout, inner) if layout.any else inner
    notes[:0] = [f"warning: {w.message}" for w in caught]
    return built, notes


def _call(
    alloc: Allocator, demand: str, wrench: FloatArray, config: ThrusterConfig
) -> CompareRecord:
    try:
        return CompareRecord.from_allocation(demand, alloc.allocate(wrench))
    except ThrustAllocError as exc:
        return CompareRecord.failed(
            demand, alloc.name, alloc.backend, config, wrench, f"raised: {exc}"
        )


# ---------------------------------------------------------------------- compare
def compare(
    config: ThrusterConfig,
    demands: Demands | ArrayLike,
    allocators: Iterable[str] | str | None = None,
    backend: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | None = None,
) -> Comparison:
    """Run allocators side by side on the same demands.

    Parameters
    ----------
    config : ThrusterConfig
        The installed layout.
    demands : Demands or array_like, shape (k, 6) or (6,)
        Demanded wrenches ``[Tx, Ty, Tz, Fx, Fy, Fz]``; arrays are named
        ``demand1...``.
    allocators : iterable of str, optional
        Registered allocator names; default: every registered allocator.
    backend : str, optional
        Solver backend for every allocator that has a ``backend`` option (those that
        have none, such as ``pinv``, ignore it). A backend given in ``options`` for one
        allocator takes precedence.
    options : mapping of str to mapping, optional
        Per-allocator keyword options, e.g. ``{"pinv": {"subset_size": 7}}``.
    failed : iterable of str or int
        Thrusters failed off (see :func:`thrustalloc.failures.apply_failures`).
    stuck : mapping of str or int to float, optional
        Thrusters stuck on, with their thrust, N.

    Returns
    -------
    Comparison
        Records refer to the full layout even with failures: thrusts of all ``n``
        thrusters, stuck ones at their stuck thrust and failed-off ones at 0 N.

    Raises
    ------
    OptionError
        Unknown allocator (the message lists the registered ones), an allocator given
        twice, or options for an allocator not compared.
    TypeError
        An option name the allocator does not have (the message lists its options).
    BackendNotFound
        Unknown or missing backend (the message lists the known ones).
    ConfigError, OptionError
        Bad ``failed`` or ``stuck`` (see :func:`~thrustalloc.failures.apply_failures`).
    """
    if not isinstance(demands, Demands):
        demands = Demands.from_array(demands)
    names = _allocator_names(allocators)
    opts = _options_for(names, backend, options)
    layout = apply_failures(config, failed, stuck)

    by_alloc: dict[str, list[CompareRecord]] = {}
    summaries = []
    for name in names:
        alloc, notes = _build(name, layout, opts[name])
        if alloc is None:
            be = str(opts[name].get("backend", ""))
            recs = [CompareRecord.failed(d, name, be, config, w, notes[-1]) for d, w in demands]
        else:
            be = alloc.backend
            recs = [_call(alloc, d, w, config) for d, w in demands]
        by_alloc[name] = recs
        summaries.append(AllocatorSummary.of(name, be, recs, notes))
    records = tuple(by_alloc[name][k] for k in range(len(demands)) for name in names)
    return Comparison(
        config=config,
        demands=demands,
        allocators=names,
        records=records,
        summaries=tuple(summaries),
        failures=layout,
    )

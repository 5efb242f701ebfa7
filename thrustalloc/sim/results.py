"""What a closed-loop run gives: :class:`SimResult` with its :class:`SimRecord`.

:func:`~thrustalloc.sim.simulate` returns a :class:`Simulation`, the results of one
manoeuvre flown with each allocator: a sequence of :class:`SimResult` in the order
the allocators were run, indexed by position or by allocator name.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import ACTIVE_RTOL
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import cdop
from thrustalloc.errors import OptionError
from thrustalloc.sim.scenario import Scenario, Settling

__all__ = ["SimRecord", "SimResult", "Simulation", "run_measures", "settling_time"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SimRecord:
    """Every step of one run.

    Attributes
    ----------
    time : ndarray, shape (K + 1,)
        Start of each control step, and the end of the run, s.
    states : ndarray, shape (K + 1, 13)
        State ``[r, v, q, w]`` at each of those times.
    wrench : ndarray, shape (K, 6)
        Body-frame wrench asked by the controller, N·m and N.
    thrusts : ndarray, shape (K, n)
        Thrusts the allocator commanded, N.
    status : ndarray of str, shape (K,)
        Status of each allocation.
    on_times : ndarray, shape (K, n), or None
        On-times from the pulse modulator, s (None for continuous thrust).
    impulse : ndarray, shape (K, n)
        Impulse each thruster really gave in each period, N·s (failures included).
    attitude_error_deg, position_error_m : ndarray, shape (K + 1,)
        Errors to the target at each time.
    names : tuple of str
        Thruster names, the order of the thrust columns.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario, simulate
    >>> record = simulate(default_scenario(duration=1.0), ["lp"])["lp"].record
    >>> record.time.shape, record.thrusts.shape  # 10 control steps of 16 thrusters
    ((11,), (10, 16))
    """

    time: FloatArray
    states: FloatArray
    wrench: FloatArray
    thrusts: FloatArray
    status: NDArray[Any]
    on_times: FloatArray | None
    impulse: FloatArray
    attitude_error_deg: FloatArray
    position_error_m: FloatArray
    names: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class SimResult:
    """The outcome of one run with one allocator.

    Attributes
    ----------
    allocator : str
        Allocator name.
    scenario : str
        Scenario name.
    fuel_Ns : float
        Total impulse of all thrusters, N·s.
    settling_time_s : float or None
        See :class:`~thrustalloc.sim.scenario.Settling`; None when the run ends
        outside the thresholds.
    final_attitude_error_deg, final_position_error_m : float
        Errors at the end of the run.
    final_rate_deg_s, final_speed_m_s : float
        Norms of the angular rate and velocity at the end.
    max_attitude_error_deg : float
        Largest attitude error after the settling time (NaN if it never settles).
    statuses : dict of str to int
        Number of allocations of each status (every status listed).
    allocate_time_us_median, allocate_time_us_max : float
        Wall time of ``allocate()`` calls, µs.
    clipped_steps : int
        Steps where a command outside the thruster limits was limited by the plant.
    run_time_s : float
        Wall time of the whole run, s.
    compiled : bool
        Whether the numba kernel integrated the dynamics.
    compile_time_s : float
        Part of ``run_time_s`` spent compiling the kernel (or loading it from numba's
        disk cache): non-zero for the first run in a process only.
    record : SimRecord
        Every step.
    mean_cdop : float
        Mean over the control steps of the CDOP of the allocator's active set (its
        thrusters commanded above ``ACTIVE_RTOL * f_max`` in magnitude, as
        ``Allocation.cdop``), in the layout's units; NaN for a run of no steps.
    rms_attitude_error_deg, rms_position_error_m : float
        Root mean square of the errors from the settling time to the end (NaN if it
        never settles).

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario, simulate
    >>> result = simulate(default_scenario(duration=1.0), ["lp"])["lp"]
    >>> result.allocator, result.statuses["optimal"], result.fuel_Ns > 0
    ('lp', 10, True)
    """

    allocator: str
    scenario: str
    fuel_Ns: float
    settling_time_s: float | None
    final_attitude_error_deg: float
    final_position_error_m: float
    final_rate_deg_s: float
    final_speed_m_s: float
    max_attitude_error_deg: float
    statuses: dict[str, int]
    allocate_time_us_median: float
    allocate_time_us_max: float
    clipped_steps: int
    run_time_s: float
    compiled: bool
    compile_time_s: float
    record: SimRecord
    mean_cdop: float = math.nan
    rms_attitude_error_deg: float = math.nan
    rms_position_error_m: float = math.nan

    def summary(self) -> dict[str, Any]:
        """The results as plain values (no record)."""
        return {
            "allocator": self.allocator,
            "scenario": self.scenario,
            "fuel_Ns": self.fuel_Ns,
            "settling_time_s": self.settling_time_s,
            "final_attitude_error_deg": self.final_attitude_error_deg,
            "final_position_error_m": self.final_position_error_m,
            "final_rate_deg_s": self.final_rate_deg_s,
            "final_speed_m_s": self.final_speed_m_s,
            "max_attitude_error_deg": self.max_attitude_error_deg,
            "statuses": dict(self.statuses),
            "allocate_time_us_median": self.allocate_time_us_median,
            "allocate_time_us_max": self.allocate_time_us_max,
            "clipped_steps": self.clipped_steps,
            "run_time_s": self.run_time_s,
            "compile_time_s": self.compile_time_s,
            "mean_cdop": self.mean_cdop,
            "rms_attitude_error_deg": self.rms_attitude_error_deg,
            "rms_position_error_m": self.rms_position_error_m,
        }


def run_measures(
    record: SimRecord, layout: ThrusterConfig, settled_at: float | None
) -> dict[str, float]:
    """Mean active-set CDOP and RMS errors after settling of a run (see :class:`SimResult`).

    Each distinct active set's CDOP is :func:`thrustalloc.cdop` of it.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.sim import default_scenario, run
    >>> sc = default_scenario(duration=1.0)
    >>> r = run(sc, ta.allocator("lp", sc.layout))
    >>> m = run_measures(r.record, sc.layout, 0.0)
    >>> first = ta.allocator("lp", sc.layout).allocate(r.record.wrench[0])
    >>> len(first.active), m["mean_cdop"] == first.cdop  # the same 4 thrusters every step
    (4, True)
    """
    active = np.abs(record.thrusts) > ACTIVE_RTOL * layout.f_max
    mean = math.nan
    if len(active):
        sets, which = np.unique(active, axis=0, return_inverse=True)
        values = np.array([cdop(layout, np.flatnonzero(row)) for row in sets])
        mean = float(values[np.ravel(which)].mean())
    out = {"mean_cdop": mean, "rms_attitude_error_deg": math.nan, "rms_position_error_m": math.nan}
    if settled_at is not None:
        after = np.asarray(record.time) >= settled_at
        for key, err in (
            ("rms_attitude_error_deg", record.attitude_error_deg),
            ("rms_position_error_m", record.position_error_m),
        ):
            out[key] = float(np.sqrt(np.mean(np.square(err[after]))))
    return out


def settling_time(
    time_s: ArrayLike, attitude_deg: ArrayLike, position_m: ArrayLike, settling: Settling
) -> float | None:
    """First time from which both errors stay within ``settling`` to the end, or None.

    Examples
    --------
    >>> from thrustalloc.sim import Settling
    >>> settling_time([0, 1, 2, 3], [2.0, 0.4, 0.6, 0.1], [0, 0, 0, 0], Settling())
    3.0
    """
    t = np.asarray(time_s, dtype=float)
    ok = (np.asarray(attitude_deg) <= settling.attitude_deg) & (
        np.asarray(position_m) <= settling.position_m
    )
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[bad[-1] + 1]) if bad.size else float(t[0])


@dataclass(frozen=True, eq=False)
class Simulation(Sequence[SimResult]):
    """The result of :func:`~thrustalloc.sim.simulate`: one run per allocator.

    A read-only sequence of :class:`SimResult`, in the order the allocators were
    run: ``sim[0]``, ``sim["lp"]``, ``for r in sim``, ``len(sim)``; a slice is a
    :class:`Simulation` of those runs.

    Attributes
    ----------
    scenario : Scenario
        The manoeuvre every allocator flew.
    results : tuple of SimResult
        One per allocator.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario, simulate
    >>> sim = simulate(default_scenario(duration=1.0), ["lp", "qp"])
    >>> sim.allocators, len(sim), sim["qp"] is sim[1]
    (('lp', 'qp'), 2, True)
    """

    scenario: Scenario
    results: tuple[SimResult, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "results", tuple(self.results))

    @property
    def allocators(self) -> tuple[str, ...]:
        """The allocator of each result, in order."""
        return tuple(r.allocator for r in self.results)

    @overload
    def __getitem__(self, key: int | str) -> SimResult: ...

    @overload
    def __getitem__(self, key: slice) -> Simulation: ...

    def __getitem__(self, key: int | str | slice) -> SimResult | Simulation:
        """The result at a position or of an allocator; a slice gives a Simulation.

        Raises
        ------
        OptionError
            For an allocator that was not run.
        IndexError
            For a position out of range.
        """
        if isinstance(key, str):
            for r in self.results:
                if r.allocator == key:
                    return r
            raise OptionError(f"allocator {key!r} was not run; run: {', '.join(self.allocators)}")
        if isinstance(key, slice):
            return Simulation(self.scenario, self.results[key])
        return self.results[key]

    def __len__(self) -> int:
        return len(self.results)

    def __iter__(self) -> Iterator[SimResult]:
        return iter(self.results)

    def summary(self) -> list[dict[str, Any]]:
        """Each result as plain values (:meth:`SimResult.summary`), in order."""
        return [r.summary() for r in self.results]

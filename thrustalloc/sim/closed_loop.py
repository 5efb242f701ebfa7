"""The closed loop: controller, allocator, optional pulse modulator, plant.

Each control step ``k`` (time ``t = k * control_period``):

1. failures whose detection time has come are passed to the allocator with
   ``set_limits`` (see :mod:`thrustalloc.sim.events`): the limits it had at the start
   of the run, with each detected thruster fixed at 0 N (off) or its stuck thrust;
2. the controller turns the state into a body-frame wrench;
3. the allocator answers with ``allocate(wrench)``;
4. continuous thrust: each thruster fires its commanded thrust for the whole period;
   pulsed: the modulator turns the thrusts into on-times and each thruster fires at its
   ``f_max`` for its on-time from the start of the period; an answer that carries its
   own on-times (the ``onoff`` allocator's) fires those, without the modulator
   (:mod:`thrustalloc.sim.valves`);
5. the plant integrates the period (RK4, see :mod:`thrustalloc.sim._kernel`), with
   failures acting from their own time.

The plant, and the controller with its sensors, are built from the scenario by
:func:`thrustalloc.sim.assembly.assemble` (orbit, disturbances, thruster errors and
response, sensor noise, integral term).

A real thruster cannot do what it is not built for: the plant fires each command
limited to the thruster's ``[f_min, f_max]`` (``clipped_steps`` counts the steps where
that changed a command by more than the limit tolerance ``LIMIT_RTOL * f_max``, which
only happens with an answer whose status is ``out_of_limits``), and an answer with
non-finite thrusts (status ``failed``) fires nothing.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL, Status
from thrustalloc.allocators.base import Allocator
from thrustalloc.errors import DemandError, OptionError
from thrustalloc.sim.assembly import assemble
from thrustalloc.sim.attitude import attitude_error_deg
from thrustalloc.sim.body import Plant, State
from thrustalloc.sim.modulator import make_modulator
from thrustalloc.sim.results import SimRecord, SimResult, run_measures, settling_time
from thrustalloc.sim.scenario import Scenario
from thrustalloc.sim.valves import check_period, valve_on_times

__all__ = ["SimRecord", "SimResult", "run", "settling_time"]

FloatArray = NDArray[np.float64]

Controller = Callable[[State, float], ArrayLike]

#: A thruster failure as the loop handles it: (time, thruster index, thrust).
Failure = tuple[float, int, float]

_STATUSES = tuple(s.value for s in Status)


def _check_wrench(w: ArrayLike, t: float) -> FloatArray:
    arr = np.asarray(w, dtype=float)
    if arr.shape != (6,):
        raise DemandError(
            f"controller at t = {t:g} s: expected a wrench of shape (6,), found {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DemandError(
            f"controller at t = {t:g} s: wrench not finite: {arr.tolist()} (the gains, "
            "mass, inertia or state are too large for floating point)"
        )
    return arr


def _check_allocator(scenario: Scenario, alloc: Allocator) -> None:
    """An allocator for the scenario's layout, with ``set_limits`` if there are events."""
    n = scenario.layout.n
    if alloc.config.n != n:
        raise OptionError(
            f"{alloc.name}: built for {alloc.config.n} thrusters, the scenario has {n}"
        )
    if scenario.events and not callable(getattr(alloc, "set_limits", None)):
        raise OptionError(
            f"{alloc.name}: failure events need an allocator with set_limits(f_min=, f_max=)"
        )


def _start_limits(alloc: Allocator, scenario: Scenario) -> tuple[FloatArray, FloatArray]:
    """What the allocator is told at the start: its limits in force, else the layout's."""
    current = getattr(alloc, "limits", None)
    if isinstance(current, tuple) and len(current) == 2:
        lo, hi = (np.array(a, dtype=float) for a in current)
        return lo, hi
    return scenario.layout.f_min.copy(), scenario.layout.f_max.copy()


def _tell(
    alloc: Allocator, notices: list[Failure], until: float, lo: FloatArray, hi: FloatArray
) -> None:
    """Pass every failure detected by ``until`` to the allocator (limits changed in place)."""
    changed = False
    while notices and notices[0][0] <= until:
        _, i, value = notices.pop(0)
        lo[i] = hi[i] = value
        changed = True
    if changed:
        alloc.set_limits(f_min=lo.copy(), f_max=hi.copy())


def _due(failures: list[Failure], t: float, until: float) -> list[Failure]:
    """Failures the plant feels before ``until``, as (time into the period, i, thrust)."""
    events = []
    while failures and failures[0][0] < until:
        ft, i, value = failures.pop(0)
        events.append((max(ft - t, 0.0), i, value))
    return events


def _on_times(modulator: Any, thrusts: FloatArray, period: float) -> FloatArray:
    """The modulator's on-times for ``thrusts``, checked to be ``n`` values in the period."""
    on = np.asarray(modulator.on_times(thrusts), dtype=float)
    if on.shape != thrusts.shape or not np.all((on >= 0) & (on <= period)):
        raise OptionError(
            f"modulator: on_times must give {thrusts.size} values in [0, {period:g}] s, "
            f"found {on.tolist()}"
        )
    return on


def _result(
    scenario: Scenario,
    alloc: Allocator,
    record: SimRecord,
    counters: tuple[int, FloatArray],
    plant: Plant,
    t_start: float,
) -> SimResult:
    """The numbers of a finished run: ``counters`` are clipped steps, allocate() times."""
    clipped, times_us = counters
    att, pos, x = record.attitude_error_deg, record.position_error_m, record.states[-1]
    ts = settling_time(record.time, att, pos, scenario.settling)
    counts = dict.fromkeys(_STATUSES, 0)
    vals, cnt = np.unique(record.status.astype(str), return_counts=True)
    counts.update({str(v): int(c) for v, c in zip(vals, cnt)})
    after = att[record.time >= ts] if ts is not None else np.array([])
    K = times_us.size
    return SimResult(
        allocator=alloc.name,
        scenario=scenario.name,
        fuel_Ns=float(record.impulse.sum()),
        settling_time_s=ts,
        final_attitude_error_deg=float(att[-1]),
        final_position_error_m=float(pos[-1]),
        final_rate_deg_s=float(np.degrees(np.linalg.norm(x[10:13]))),
        final_speed_m_s=float(np.linalg.norm(x[3:6])),
        max_attitude_error_deg=float(after.max()) if after.size else math.nan,
        statuses=counts,
        allocate_time_us_median=float(statistics.median(times_us)) if K else math.nan,
        allocate_time_us_max=float(times_us.max()) if K else math.nan,
        clipped_steps=clipped,
        run_time_s=time.perf_counter() - t_start,
        compiled=plant.compiled,
        compile_time_s=plant.compile_time,
        record=record,
        **run_measures(record, scenario.layout, ts),
    )


def run(
    scenario: Scenario,
    alloc: Allocator,
    *,
    controller: Controller | None = None,
    modulator: Any = None,
    compiled: bool = True,
) -> SimResult:
    """Run one manoeuvre with one allocator.

    Parameters
    ----------
    scenario : Scenario
        The manoeuvre.
    alloc : Allocator
        Built for ``scenario.layout`` (it is told of failures with ``set_limits``).
    controller : callable, optional
        ``(state, t) -> wrench``; default the scenario's PD or PID controller
        (``scenario_controller``). It sees the state
        through the scenario's sensors, and is reset first if it has ``reset()``.
    modulator : object, optional
        Anything with ``on_times(thrusts) -> seconds`` (and optionally ``reset()``,
        called first); default: one built from ``scenario.pulses``, or continuous
        thrust when that is None.
    compiled : bool
        Integrate with the numba kernel (default) or the same code in plain Python.

    Returns
    -------
    SimResult
        The run's numbers and its :class:`SimRecord`.

    Raises
    ------
    OptionError
        An allocator for another layout, or events for an allocator without
        ``set_limits``, or a modulator giving on-times outside ``[0, period]``.
    DemandError
        A controller returning something other than 6 finite numbers.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.sim import default_scenario
    >>> sc = default_scenario(duration=1.0)
    >>> r = run(sc, ta.allocator("lp", sc.layout))
    >>> r.record.thrusts.shape, r.statuses["optimal"]
    ((10, 16), 10)
    """
    _check_allocator(scenario, alloc)
    check_period(alloc, scenario.control_period)
    t_start = time.perf_counter()
    parts = assemble(scenario, controller=controller, compiled=compiled)
    controller, plant = parts.controller, parts.plant
    if modulator is None and scenario.pulses is not None:
        modulator = make_modulator(scenario)
    if modulator is not None and callable(getattr(modulator, "reset", None)):
        modulator.reset()
    cfg = scenario.layout
    hardware = scenario.thrusters or cfg
    K, period, n = scenario.steps, scenario.control_period, cfg.n
    f_lo, f_hi = hardware.f_min.copy(), hardware.f_max.copy()  # what the valves can do
    slack = LIMIT_RTOL * f_hi
    full = np.full(n, period)

    # failures: (time, index, thrust) for the plant, (time + delay, ...) for the allocator
    failures = sorted((ev.time, ev.index(cfg), ev.thrust) for ev in scenario.events)
    notices = sorted((ev.time + ev.delay, ev.index(cfg), ev.thrust) for ev in scenario.events)
    lim_lo, lim_hi = _start_limits(alloc, scenario)

    states = np.empty((K + 1, 13))
    wrench = np.empty((K, 6))
    thrusts = np.empty((K, n))
    status = np.empty(K, dtype=object)
    on_times = np.empty((K, n))
    pulsed = modulator is not None
    impulse = np.empty((K, n))
    times_us = np.empty(K)
    clipped = 0
    x = scenario.initial.vector().astype(float)
    states[0] = x
    eps = 1e-9 * period
    for k in range(K):
        t = k * period
        if notices:
            _tell(alloc, notices, t + eps, lim_lo, lim_hi)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            w = controller(State.from_vector(x), t)
        w = _check_wrench(w, t)
        c0 = time.perf_counter()
        a = alloc.allocate(w)
        times_us[k] = (time.perf_counter() - c0) * 1e6
        f = a.thrusts
        wrench[k], thrusts[k], status[k] = w, f, a.status.value
        if not np.all(np.isfinite(f)):
            f = np.zeros(n)
        limited = np.minimum(np.maximum(f, f_lo), f_hi)
        if np.any(np.abs(limited - f) > slack):
            clipped += 1
        valves = valve_on_times(a, period)
        if valves is not None:  # the allocator timed the valves itself
            levels, on, pulsed = f_hi, valves, True
            on_times[k] = on
        elif modulator is None:
            levels, on = limited, full
            on_times[k] = on
        else:
            on = on_times[k] = _on_times(modulator, limited, period)  # type: ignore[index]
            levels = f_hi
        events = _due(failures, t, t + period - eps) if failures else []
        impulse[k] = plant.advance(x, levels, on, period, events, t=t)
        states[k + 1] = x
    tgrid = np.arange(K + 1) * period
    with np.errstate(over="ignore"):  # a run that went far away: inf, not a warning
        att = attitude_error_deg(states[:, 6:10], scenario.target_attitude)
        pos = np.linalg.norm(states[:, 0:3] - scenario.target_position, axis=1)
        record = SimRecord(
            tgrid,
            states,
            wrench,
            thrusts,
            status,
            on_times if pulsed else None,
            impulse,
            att,
            pos,
            cfg.names,
        )
        return _result(scenario, alloc, record, (clipped, times_us), plant, t_start)

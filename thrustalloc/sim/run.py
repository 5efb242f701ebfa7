"""The closed loop: controller, allocator, optional pulse modulator, plant.

Each control step ``k`` (time ``t = k * control_period``):

1. failures whose detection time has come are passed to the allocator with
   ``set_limits`` (see :mod:`thrustalloc.sim.events`): the limits it had at the start
   of the run, with each detected thruster fixed at 0 N (off) or its stuck thrust;
2. the controller turns the state into a body-frame wrench;
3. the allocator answers with ``allocate(wrench)``;
4. continuous thrust: each thruster fires its commanded thrust for the whole period;
   pulsed: the modulator turns the thrusts into on-times and each thruster fires at its
   ``f_max`` for its on-time from the start of the period;
5. the plant integrates the period (RK4, see :mod:`thrustalloc.sim._kernel`), with
   failures acting from their own time.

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
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import LIMIT_RTOL, Status
from thrustalloc.allocators.base import Allocator, available_allocators, get_allocator_class
from thrustalloc.errors import DemandError, OptionError
from thrustalloc.sim.body import Plant, State, attitude_error_deg
from thrustalloc.sim.controller import PDController
from thrustalloc.sim.scenario import Scenario, Settling

__all__ = ["SimRecord", "SimResult", "run", "settling_time", "simulate"]

FloatArray = NDArray[np.float64]

Controller = Callable[[State, float], ArrayLike]

_STATUSES = tuple(s.value for s in Status)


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
        }


def settling_time(
    time_s: ArrayLike, attitude_deg: ArrayLike, position_m: ArrayLike, settling: Settling
) -> float | None:
    """First time from which both errors stay within ``settling`` to the end, or None."""
    t = np.asarray(time_s, dtype=float)
    ok = (np.asarray(attitude_deg) <= settling.attitude_deg) & (
        np.asarray(position_m) <= settling.position_m
    )
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[bad[-1] + 1]) if bad.size else float(t[0])


def _make_modulator(scenario: Scenario) -> Any:
    from thrustalloc.sim.scenario import check_pulses

    assert scenario.pulses is not None
    check_pulses(scenario.pulses, scenario.layout, scenario.control_period)
    from thrustalloc.pulses import PulseModulator

    return PulseModulator(scenario.layout.f_max, scenario.control_period, **scenario.pulses)


def _check_wrench(w: ArrayLike, t: float) -> FloatArray:
    arr = np.asarray(w, dtype=float)
    if arr.shape != (6,):
        raise DemandError(
            f"controller at t = {t:g} s: expected a wrench of shape (6,), found {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DemandError(f"controller at t = {t:g} s: wrench not finite: {arr.tolist()}")
    return arr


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
        ``(state, t) -> wrench``; default the scenario's :class:`PDController`.
    modulator : object, optional
        Anything with ``on_times(thrusts) -> seconds`` (and optionally ``reset()``,
        called first); default: one built from ``scenario.pulses``, or continuous
        thrust when that is None.
    compiled : bool
        Integrate with the numba kernel (default) or the same code in plain Python.

    Raises
    ------
    OptionError
        An allocator for another layout, or events for an allocator without
        ``set_limits``, or a modulator giving on-times outside ``[0, period]``.
    DemandError
        A controller returning something other than 6 finite numbers.
    """
    cfg = scenario.layout
    if alloc.config.n != cfg.n:
        raise OptionError(
            f"{alloc.name}: built for {alloc.config.n} thrusters, the scenario has {cfg.n}"
        )
    if scenario.events and not callable(getattr(alloc, "set_limits", None)):
        raise OptionError(
            f"{alloc.name}: failure events need an allocator with set_limits(f_min=, f_max=)"
        )
    t_start = time.perf_counter()
    if controller is None:
        controller = PDController(
            scenario.body, scenario.target_attitude, scenario.target_position, scenario.gains
        )
    if modulator is None and scenario.pulses is not None:
        modulator = _make_modulator(scenario)
    if modulator is not None and callable(getattr(modulator, "reset", None)):
        modulator.reset()
    hardware = scenario.thrusters or cfg
    plant = Plant(
        hardware,
        scenario.body,
        scenario.dynamics_step,
        scenario.thrust_scale,
        compiled=compiled,
    )
    K, period, n = scenario.steps, scenario.control_period, cfg.n
    f_lo, f_hi = hardware.f_min.copy(), hardware.f_max.copy()  # what the valves can do
    slack = LIMIT_RTOL * f_hi
    full = np.full(n, period)

    # failures: (time, index, thrust) for the plant, (time + delay, ...) for the allocator
    failures = sorted((ev.time, ev.index(cfg), ev.thrust) for ev in scenario.events)
    notices = sorted((ev.time + ev.delay, ev.index(cfg), ev.thrust) for ev in scenario.events)
    # what the allocator is told: its limits in force at the start, changed by events
    current = getattr(alloc, "limits", None)
    if isinstance(current, tuple) and len(current) == 2:
        lim_lo, lim_hi = (np.array(a, dtype=float) for a in current)
    else:
        lim_lo, lim_hi = cfg.f_min.copy(), cfg.f_max.copy()

    states = np.empty((K + 1, 13))
    wrench = np.empty((K, 6))
    thrusts = np.empty((K, n))
    status = np.empty(K, dtype=object)
    on_times = np.empty((K, n)) if modulator is not None else None
    impulse = np.empty((K, n))
    times_us = np.empty(K)
    clipped = 0
    x = scenario.initial.vector().astype(float)
    states[0] = x
    eps = 1e-9 * period
    for k in range(K):
        t = k * period
        changed = False
        while notices and notices[0][0] <= t + eps:
            _, i, value = notices.pop(0)
            lim_lo[i] = lim_hi[i] = value
            changed = True
        if changed:
            alloc.set_limits(f_min=lim_lo.copy(), f_max=lim_hi.copy())  # type: ignore[attr-defined]
        w = _check_wrench(controller(State.from_vector(x), t), t)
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
        if modulator is None:
            levels, on = limited, full
        else:
            on = np.asarray(modulator.on_times(limited), dtype=float)
            if on.shape != (n,) or not np.all((on >= 0) & (on <= period)):
                raise OptionError(
                    f"modulator: on_times must give {n} values in [0, {period:g}] s, "
                    f"found {on.tolist()}"
                )
            on_times[k] = on  # type: ignore[index]
            levels = f_hi
        events = []
        while failures and failures[0][0] < t + period - eps:
            ft, i, value = failures.pop(0)
            events.append((max(ft - t, 0.0), i, value))
        impulse[k] = plant.advance(x, levels, on, period, events)
        states[k + 1] = x
    tgrid = np.arange(K + 1) * period
    att = attitude_error_deg(states[:, 6:10], scenario.target_attitude)
    pos = np.linalg.norm(states[:, 0:3] - scenario.target_position, axis=1)
    ts = settling_time(tgrid, att, pos, scenario.settling)
    counts = {s: 0 for s in _STATUSES}
    vals, cnt = np.unique(status.astype(str), return_counts=True)
    counts.update({str(v): int(c) for v, c in zip(vals, cnt)})
    record = SimRecord(
        tgrid, states, wrench, thrusts, status, on_times, impulse, att, pos, cfg.names
    )
    after = att[tgrid >= ts] if ts is not None else np.array([])
    return SimResult(
        allocator=alloc.name,
        scenario=scenario.name,
        fuel_Ns=float(impulse.sum()),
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
    )


def allocator_names(names: Any, scenario: Scenario) -> tuple[str, ...]:
    """The allocators to run: ``names``, else the scenario's, else every registered one.

    Raises
    ------
    OptionError
        Unknown or repeated names (the message lists the registered ones).
    """
    if names is None:
        names = scenario.allocators or tuple(available_allocators())
    elif isinstance(names, str):
        names = (names,)
    names = tuple(names)
    if not names:
        raise OptionError(f"no allocator given; available: {', '.join(available_allocators())}")
    seen: set[str] = set()
    for name in names:
        get_allocator_class(name)
        if name in seen:
            raise OptionError(f"allocator {name!r} given twice")
        seen.add(name)
    return names


def allocator_options(
    names: tuple[str, ...],
    scenario: Scenario,
    backend: str | None,
    options: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, dict[str, Any]]:
    """Options of each allocator: the scenario's, updated by ``options`` and ``backend``.

    Raises
    ------
    OptionError
        Options for an allocator not run, or an option the allocator does not have.
    """
    merged: dict[str, dict[str, Any]] = {k: dict(v) for k, v in scenario.options.items()}
    for k, v in (options or {}).items():
        merged.setdefault(k, {}).update(v)
    extra = [k for k in merged if k not in names]
    if extra and options:
        raise OptionError(
            f"options given for {', '.join(map(repr, extra))}, which is not run; "
            f"run: {', '.join(names)}"
        )
    out = {}
    for name in names:
        cls = get_allocator_class(name)
        opts = merged.get(name, {})
        valid = cls.option_names()
        for key in opts:
            if key not in valid:
                raise OptionError(
                    f"{name}: unknown option {key!r}; its options are: "
                    f"{', '.join(valid) if valid else '(none)'}"
                )
        if backend is not None and "backend" in valid:
            opts.setdefault("backend", backend)
        out[name] = opts
    return out


def simulate(
    scenario: Scenario | str | None = None,
    allocators: Any = None,
    *,
    backend: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    controller: Controller | None = None,
    modulator: Any = None,
    compiled: bool = True,
    runs: int | None = None,
    seed: int = 0,
    dispersions: Any = None,
    scheduler: Any = None,
    chunk_size: int = 4,
    progress: bool | None = None,
) -> Any:
    """Run one manoeuvre with each allocator (or, with ``runs``, a campaign).

    Parameters
    ----------
    scenario : Scenario or str or path, optional
        A scenario, or a TOML scenario file; default :func:`default_scenario`.
    allocators : str or iterable of str, optional
        Allocator names; default the scenario's ``allocators``, else every registered
        allocator.
    backend : str, optional
        Solver backend for every allocator that takes one.
    options : mapping of str to mapping, optional
        Allocator options by name (over the scenario's).
    controller, modulator, compiled
        As in :func:`run`; a modulator object is reset before each run.

    runs, seed, dispersions, scheduler, chunk_size, progress
        With ``runs``: a campaign of that many dispersed runs per allocator, as
        :func:`thrustalloc.sim.campaign` (``scheduler``: None in-process, ``"local"``,
        ``"local:N"``, an address or a ``distributed.Client``). Without, ``scheduler``
        must be None.

    Returns
    -------
    list of SimResult, or Campaign
        One result per allocator, in order; a
        :class:`~thrustalloc.sim.campaign.Campaign` when ``runs`` is given.
    """
    if runs is not None:
        if modulator is not None:
            raise OptionError(
                "modulator: a campaign builds its modulators from the scenario's pulses; "
                "give pulses in the scenario instead"
            )
        from thrustalloc.sim.campaign import campaign

        return campaign(
            scenario,
            allocators,
            runs=runs,
            seed=seed,
            dispersions=dispersions,
            backend=backend,
            options=options,
            controller=controller,
            scheduler=scheduler,
            chunk_size=chunk_size,
            progress=progress,
            compiled=compiled,
        )
    if scheduler is not None:
        raise OptionError("scheduler: only for campaigns; give runs=N as well")
    from thrustalloc.allocators import allocator as build
    from thrustalloc.sim.scenario import default_scenario, load_scenario

    if scenario is None:
        scenario = default_scenario()
    elif not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    names = allocator_names(allocators, scenario)
    opts = allocator_options(names, scenario, backend, options)
    if backend is not None:
        from thrustalloc.solvers import get_backend

        get_backend(backend)
    results = []
    for name in names:
        alloc = build(name, scenario.layout, **opts[name])
        results.append(
            run(scenario, alloc, controller=controller, modulator=modulator, compiled=compiled)
        )
    return results

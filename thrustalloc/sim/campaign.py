"""Campaigns: many dispersed runs of one manoeuvre, in-process or on Dask.

Each run ``i`` of a campaign with seed ``S`` draws its dispersions from its own random
stream, ``numpy.random.default_rng(SeedSequence(S, spawn_key=(i,)))``, in a fixed order,
so a run's result depends only on ``S`` and ``i``: not on the scheduler, the number of
workers or the chunking. Runs are cut into chunks of ``chunk_size`` runs of one
allocator; a chunk builds its allocator once and resets its limits before each run
(``reset_limits``), and :func:`thrustalloc.parallel.map_chunks` runs the chunks where
``scheduler`` says.

Dispersions (each 0 switches it off):

- initial attitude: a rotation about a random axis by an angle drawn from
  ``N(0, attitude_deg)``; initial rate: each body axis from ``N(0, rate_deg_s)``;
- thruster misalignment: each direction tilted about a random perpendicular axis by an
  angle drawn from ``N(0, misalignment_deg)`` (the allocator keeps the nominal layout);
- thrust scale: each thruster's true thrust is its command times ``1 + N(0,
  thrust_scale)``;
- centre of mass: each axis offset from the layout's ``com`` by ``N(0, com_offset_m)``;
- failure times: each event of the scenario moves by ``U(-event_time_s, event_time_s)``
  (kept within the run);
- a random failure (``random_failure = "off"`` or ``"stuck"``): one thruster drawn at
  random fails at a time drawn from ``U(failure_window)`` and is detected
  ``failure_delay`` s later; a stuck one at a thrust drawn from ``U(0, f_max)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.sim.body import RigidBody, State, quat_from_axis_angle, quat_mul
from thrustalloc.sim.events import EVENT_KINDS, Event
from thrustalloc.sim.scenario import Scenario

__all__ = [
    "PERCENTILES",
    "TIMING_KEYS",
    "Campaign",
    "CampaignRun",
    "Dispersions",
    "campaign",
    "dispersed_scenario",
]

FloatArray = NDArray[np.float64]

#: Percentiles of the campaign summary.
PERCENTILES = (5, 50, 95)

#: Keys of a run record that are wall-clock measurements (differ from run to run).
TIMING_KEYS = ("allocate_time_us_median", "allocate_time_us_max", "run_time_s")

#: Quantities the summary gives percentiles of.
SUMMARY_KEYS = (
    "fuel_Ns",
    "settling_time_s",
    "final_attitude_error_deg",
    "final_position_error_m",
    "allocate_time_us_median",
)


@dataclass(frozen=True)
class Dispersions:
    """Standard deviations (or half-widths) of the dispersions of a campaign.

    See the module docstring for how each is drawn. The defaults are those of a
    typical small-spacecraft campaign: 5° and 0.05°/s initial attitude and rate, 0.5°
    thruster misalignment, 2 % thrust scale, 5 mm centre-of-mass offset, no failures.
    """

    attitude_deg: float = 5.0
    rate_deg_s: float = 0.05
    misalignment_deg: float = 0.5
    thrust_scale: float = 0.02
    com_offset_m: float = 0.005
    event_time_s: float = 0.0
    random_failure: str | None = None
    failure_window: tuple[float, float] | None = None
    failure_delay: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "attitude_deg",
            "rate_deg_s",
            "misalignment_deg",
            "thrust_scale",
            "com_offset_m",
            "event_time_s",
            "failure_delay",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v < math.inf):
                raise ConfigError(f"dispersions {name}: expected a number >= 0, found {v!r}")
            object.__setattr__(self, name, float(v))
        if self.random_failure is not None and self.random_failure not in EVENT_KINDS:
            raise ConfigError(
                f"dispersions random_failure {self.random_failure!r}: use one of "
                f"{', '.join(EVENT_KINDS)}, or leave it out for none"
            )
        if self.failure_window is not None:
            w = self.failure_window
            ok = (
                isinstance(w, (list, tuple))
                and len(w) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w)
                and 0 <= w[0] <= w[1] < math.inf
            )
            if not ok:
                raise ConfigError(
                    f"dispersions failure_window {w!r}: expected [start, end] in s, "
                    "0 <= start <= end"
                )
            object.__setattr__(self, "failure_window", (float(w[0]), float(w[1])))


def _tilt(d: FloatArray, angle: float, rng: np.random.Generator) -> FloatArray:
    """Unit vector ``d`` tilted by ``angle`` (rad) about a random perpendicular axis."""
    a = np.cross(d, rng.normal(size=3))
    norm = np.linalg.norm(a)
    if norm < 1e-12 or angle == 0:
        return d
    a /= norm
    # Rodrigues: a is perpendicular to d
    out = d * math.cos(angle) + np.cross(a, d) * math.sin(angle)
    return out / np.linalg.norm(out)


def run_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of run ``index`` of a campaign seeded ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def dispersed_scenario(
    scenario: Scenario, dispersions: Dispersions, seed: int, index: int
) -> tuple[Scenario, dict[str, Any]]:
    """Run ``index`` of a campaign: the scenario with its draws, and what was drawn.

    Returns
    -------
    Scenario, dict
        The dispersed scenario, and the draws as plain values (initial attitude offset
        in degrees, rate norm, largest misalignment, thrust scale range, centre-of-mass
        offset, failure).
    """
    d = dispersions
    rng = run_rng(seed, index)
    cfg = scenario.layout
    # the order of draws is fixed: every quantity is drawn, even when its sigma is 0
    axis = rng.normal(size=3)
    angle = math.radians(d.attitude_deg) * rng.normal()
    rate = math.radians(d.rate_deg_s) * rng.normal(size=3)
    tilts = math.radians(d.misalignment_deg) * rng.normal(size=cfg.n)
    scale = 1.0 + d.thrust_scale * rng.normal(size=cfg.n)
    com = d.com_offset_m * rng.normal(size=3)
    shifts = rng.uniform(-1, 1, size=len(scenario.events)) * d.event_time_s
    fail_index = int(rng.integers(cfg.n))
    fail_u, stuck_u = rng.uniform(), rng.uniform()

    q0 = quat_mul(scenario.initial.attitude, quat_from_axis_angle(axis, angle))
    q0 /= np.linalg.norm(q0)
    initial = State(
        scenario.initial.position.copy(),
        scenario.initial.velocity.copy(),
        q0,
        scenario.initial.rate + rate,
    )
    base = scenario.thrusters or cfg
    dirs = np.array([_tilt(base.directions[i], tilts[i], rng) for i in range(cfg.n)])
    thrusters = ThrusterConfig(
        names=base.names,
        positions=base.positions,
        directions=dirs,
        f_max=base.f_max,
        f_min=base.f_min,
        com=base.com,
    )
    true_com = (scenario.body.com if scenario.body.com is not None else cfg.com) + com
    body = RigidBody(scenario.body.mass, scenario.body.inertia, true_com)
    events = [
        replace(ev, time=min(max(ev.time + s, 0.0), scenario.duration))
        for ev, s in zip(scenario.events, shifts)
    ]
    failure = None
    if d.random_failure is not None:
        lo, hi = d.failure_window or (0.0, scenario.duration)
        hi = min(hi, scenario.duration)
        t = lo + (hi - lo) * fail_u
        thrust = float(
            cfg.f_min[fail_index] + (cfg.f_max[fail_index] - cfg.f_min[fail_index]) * stuck_u
        )
        ev = Event(
            d.random_failure,
            fail_index,
            t,
            d.failure_delay,
            thrust if d.random_failure == "stuck" else 0.0,
        )
        events.append(ev)
        failure = f"{cfg.names[fail_index]} {d.random_failure} at {t:.1f} s"
    total_scale = scale if scenario.thrust_scale is None else scale * scenario.thrust_scale
    out = scenario.replace(
        initial=initial,
        thrusters=thrusters,
        thrust_scale=np.maximum(total_scale, 0.0),
        body=body,
        events=tuple(events),
        name=f"{scenario.name} #{index}",
    )
    draws = {
        "initial_attitude_offset_deg": abs(math.degrees(angle)),
        "initial_rate_deg_s": math.degrees(float(np.linalg.norm(rate))),
        "max_misalignment_deg": math.degrees(float(np.abs(tilts).max())) if cfg.n else 0.0,
        "thrust_scale_min": float(scale.min()),
        "thrust_scale_max": float(scale.max()),
        "com_offset_m": float(np.linalg.norm(com)),
        "failure": failure,
    }
    return out, draws


@dataclass(frozen=True)
class CampaignRun:
    """One run of a campaign: its index, allocator, draws and results (no record)."""

    index: int
    allocator: str
    draws: Mapping[str, Any]
    results: Mapping[str, Any]

    def as_dict(self, timings: bool = True) -> dict[str, Any]:
        """Plain values: ``run``, the results' keys, then the draws.

        ``timings=False`` leaves out the wall-clock keys (:data:`TIMING_KEYS`).
        """
        out = {"run": self.index, **self.results, **self.draws}
        if not timings:
            for key in TIMING_KEYS:
                out.pop(key, None)
        return out


@dataclass(frozen=True)
class Campaign:
    """The result of :func:`campaign`.

    Attributes
    ----------
    runs : tuple of CampaignRun
        One per run and allocator, allocator-major, runs in index order.
    summary : tuple of dict
        Per allocator: number of runs, how many settled, and the 5th, 50th and 95th
        percentiles and the maximum of fuel, settling time (over the runs that
        settled), final errors and allocate() time.
    seed : int
        The campaign seed.
    dispersions : Dispersions
        What was dispersed.
    """

    runs: tuple[CampaignRun, ...]
    summary: tuple[dict[str, Any], ...]
    seed: int
    dispersions: Dispersions

    def records(self, timings: bool = True) -> list[dict[str, Any]]:
        """Every run as plain values (see :meth:`CampaignRun.as_dict`)."""
        return [r.as_dict(timings) for r in self.runs]


def _chunk_runs(context: tuple[Any, ...], chunk: tuple[str, Sequence[int]]) -> list[CampaignRun]:
    """Run one chunk: one allocator built once, then each run of the chunk."""
    from thrustalloc.allocators import allocator as build
    from thrustalloc.sim.run import run

    scenario, dispersions, seed, options, controller, compiled = context
    name, indices = chunk
    alloc = build(name, scenario.layout, **options.get(name, {}))
    out = []
    for i in indices:
        sc, draws = dispersed_scenario(scenario, dispersions, seed, i)
        if callable(getattr(alloc, "reset_limits", None)):
            alloc.reset_limits()
        if alloc.options.get("max_rate") is not None:
            alloc.set_previous(None)  # type: ignore[attr-defined]
        res = run(sc, alloc, controller=controller, compiled=compiled)
        summary = {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in res.summary().items()
            if k not in ("scenario", "compile_time_s")
        }
        out.append(CampaignRun(i, name, draws, summary))
    return out


def _percentiles(values: Sequence[float]) -> dict[str, float | None]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {**{f"p{p}": None for p in PERCENTILES}, "max": None}
    pct = np.percentile(v, PERCENTILES)
    return {**{f"p{p}": float(x) for p, x in zip(PERCENTILES, pct)}, "max": float(v.max())}


def summarise(runs: Sequence[CampaignRun], names: Sequence[str]) -> tuple[dict[str, Any], ...]:
    """Per-allocator summary of campaign runs (see :class:`Campaign`)."""
    out = []
    for name in names:
        mine = [r.results for r in runs if r.allocator == name]
        statuses: dict[str, int] = {}
        for r in mine:
            for k, v in r["statuses"].items():
                statuses[k] = statuses.get(k, 0) + v
        row: dict[str, Any] = {
            "allocator": name,
            "runs": len(mine),
            "settled": sum(r["settling_time_s"] is not None for r in mine),
            "statuses": statuses,
        }
        for key in SUMMARY_KEYS:
            row[key] = _percentiles([r[key] for r in mine])
        out.append(row)
    return tuple(out)


def campaign(
    scenario: Scenario | str | None = None,
    allocators: Any = None,
    *,
    runs: int = 64,
    seed: int = 0,
    dispersions: Dispersions | None = None,
    backend: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    controller: Any = None,
    scheduler: Any = None,
    chunk_size: int = 4,
    progress: bool | None = None,
    compiled: bool = True,
) -> Campaign:
    """Fly ``runs`` dispersed copies of a manoeuvre with each allocator.

    Parameters
    ----------
    scenario : Scenario or str or path, optional
        The nominal manoeuvre (default :func:`~thrustalloc.sim.default_scenario`).
    allocators : str or iterable of str, optional
        As in :func:`~thrustalloc.sim.simulate`.
    runs : int
        Number of dispersed runs per allocator.
    seed : int
        Campaign seed; run ``i`` uses its own stream (module docstring).
    dispersions : Dispersions, optional
        Default: the scenario's, else :class:`Dispersions`.
    backend, options
        As in :func:`~thrustalloc.sim.simulate`.
    controller : callable, optional
        ``(state, t) -> wrench`` (picklable for Dask); default the PD controller.
    scheduler : None, "local", "local:N", "tcp://host:port" or distributed.Client
        Where the chunks run (:mod:`thrustalloc.parallel`); default in-process.
    chunk_size : int
        Runs per chunk (each chunk builds its allocator once).
    progress : bool, optional
        Progress bar on standard error (default: when it is a terminal).
    compiled : bool
        Use the numba kernel.

    Returns
    -------
    Campaign
        The same records (but for the wall-clock keys :data:`TIMING_KEYS`) on any
        scheduler with the same ``chunk_size``. Across chunk sizes, allocators whose
        solver warm-starts from the previous call (``qp``) may differ in the last
        digits (solver tolerance); ``lp``, ``pinv`` and ``nullspace`` do not.
    """
    from thrustalloc.parallel import map_chunks, parse_positive_int, resolve_scheduler
    from thrustalloc.sim.run import allocator_names, allocator_options
    from thrustalloc.sim.scenario import default_scenario, load_scenario

    runs = parse_positive_int(runs, "runs")
    chunk_size = parse_positive_int(chunk_size, "chunk_size")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptionError(f"seed {seed!r}: expected an integer >= 0")
    if scenario is None:
        scenario = default_scenario()
    elif not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    dispersions = dispersions or scenario.dispersions or Dispersions()
    if not isinstance(dispersions, Dispersions):
        raise OptionError(f"dispersions: expected Dispersions, found {type(dispersions).__name__}")
    names = allocator_names(allocators, scenario)
    opts = allocator_options(names, scenario, backend, options)
    if backend is not None:
        from thrustalloc.solvers import get_backend

        get_backend(backend)
    sched = resolve_scheduler(scheduler)  # a bad address stops here, before any work
    chunks = [
        (name, tuple(range(start, min(start + chunk_size, runs))))
        for name in names
        for start in range(0, runs, chunk_size)
    ]
    context = (scenario, dispersions, int(seed), opts, controller, compiled)
    results = map_chunks(
        _chunk_runs,
        chunks,
        scheduler=sched,
        context=context,
        total=runs * len(names),
        weight=lambda c: len(c[1]),
        progress=progress,
        desc="campaign",
        unit="run",
    )
    flat = tuple(r for chunk in results for r in chunk)
    return Campaign(flat, summarise(flat, names), int(seed), dispersions)


def dispersions_from_dict(data: Mapping[str, Any], where: str = "dispersions") -> Dispersions:
    """Dispersions from a ``[dispersions]`` table of a scenario file.

    Raises
    ------
    ConfigError
        For an unknown key or a bad value.
    """
    from thrustalloc.files import _unknown_keys

    valid = tuple(asdict(Dispersions()))
    _unknown_keys(data, valid, where)
    try:
        return Dispersions(**data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {str(exc).removeprefix('dispersions ')}") from None

"""Campaigns: many dispersed runs of one manoeuvre, in-process or on Dask.

Each run draws its dispersions from its own random stream
(:mod:`thrustalloc.sim.dispersions`), so a run's result depends only on the campaign
seed and its index: not on the scheduler, the number of workers or the chunking. Runs
are cut into chunks of ``chunk_size`` runs of one allocator, drawn lazily (a campaign
holds its finished runs, never a list of all its chunks); a chunk builds its allocator
once and resets its limits before each run (``reset_limits``), and
:func:`thrustalloc.parallel.imap_chunks` runs the chunks where ``scheduler`` says.

A campaign has at most ``MAX_RUNS`` runs per allocator. Interrupted (Ctrl-C), it
stops the runs, shuts down a cluster it started, and raises
:class:`~thrustalloc.interrupts.Interrupted` whose ``partial`` is the
:class:`Campaign` of the runs that finished, with ``complete=False`` (in-process every
finished run is kept; on Dask every finished chunk).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from thrustalloc.allocators import allocator as build
from thrustalloc.allocators.selection import allocator_names, options_for
from thrustalloc.errors import OptionError
from thrustalloc.interrupts import Interrupted
from thrustalloc.parallel import imap_chunks, resolve_scheduler
from thrustalloc.sim.closed_loop import run
from thrustalloc.sim.dispersions import Dispersions, dispersed_scenario
from thrustalloc.sim.scenario import Scenario, default_scenario
from thrustalloc.sim.scenario_file import load_scenario
from thrustalloc.sim.valves import with_control_period
from thrustalloc.validate import parse_int, parse_positive_int

__all__ = [
    "MAX_RUNS",
    "PERCENTILES",
    "TIMING_KEYS",
    "Campaign",
    "CampaignRun",
    "Dispersions",
    "campaign",
    "check_runs",
    "dispersed_scenario",
    "summarise",
]

#: Most runs per allocator in one campaign (each finished run is kept, about 4 kB).
MAX_RUNS = 100_000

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
class CampaignRun:
    """One run of a campaign: its index, allocator, draws and results (no record).

    Examples
    --------
    >>> from thrustalloc.sim import campaign, default_scenario
    >>> c = campaign(default_scenario(duration=1.0), ["lp"], runs=2, progress=False)
    >>> run = c.runs[1]
    >>> run.index, run.allocator, "initial_rate_deg_s" in run.draws, run.results["allocator"]
    (1, 'lp', True, 'lp')
    """

    index: int
    allocator: str
    draws: Mapping[str, Any]
    results: Mapping[str, Any]

    def as_dict(self, timings: bool = True) -> dict[str, Any]:
        """Plain values: ``run``, the results' keys, then the draws.

        ``timings=False`` leaves out the wall-clock keys (``TIMING_KEYS``).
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
    requested : int or None
        Runs per allocator asked for (None: as many as there are).
    complete : bool
        False when the campaign was interrupted: ``runs`` and ``summary`` hold only the
        runs that finished.

    Examples
    --------
    >>> from thrustalloc.sim import campaign, default_scenario
    >>> c = campaign(default_scenario(duration=1.0), ["lp"], runs=2, progress=False)
    >>> len(c.runs), c.seed, c.complete, len(c.summary)  # one summary row per allocator
    (2, 0, True, 1)
    """

    runs: tuple[CampaignRun, ...]
    summary: tuple[dict[str, Any], ...]
    seed: int
    dispersions: Dispersions
    requested: int | None = None
    complete: bool = True

    def records(self, timings: bool = True) -> list[dict[str, Any]]:
        """Every run as plain values (see :meth:`CampaignRun.as_dict`)."""
        return [r.as_dict(timings) for r in self.runs]


def _chunk_runs(context: tuple[Any, ...], chunk: tuple[str, Sequence[int]]) -> list[CampaignRun]:
    """Run one chunk: one allocator built once, then each run of the chunk."""
    scenario, dispersions, seed, options, controller, compiled = context
    name, indices = chunk
    alloc = build(name, scenario.layout, **options.get(name, {}))
    out: list[CampaignRun] = []
    try:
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
    except KeyboardInterrupt:  # in-process: keep the runs of this chunk that finished
        raise Interrupted("campaign interrupted", partial=out) from None
    return out


def check_runs(runs: Any, what: str = "runs") -> int:
    """``runs`` as a count of runs per allocator, at most ``MAX_RUNS``.

    Raises
    ------
    OptionError
        For what is not a positive integer, or above the limit.

    Examples
    --------
    >>> check_runs("200", "--runs")
    200
    """
    n = parse_positive_int(runs, what)
    if n > MAX_RUNS:
        raise OptionError(
            f"{what} {n:,}: above the limit of {MAX_RUNS:,} runs per allocator (MAX_RUNS); "
            "run several campaigns with different seeds"
        )
    return n


def _chunks(names: Sequence[str], runs: int, size: int) -> Iterator[tuple[str, range]]:
    """The chunks of a campaign, one at a time: (allocator, run indices)."""
    for name in names:
        for start in range(0, runs, size):
            yield name, range(start, min(start + size, runs))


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
        The same records (but for the wall-clock keys ``TIMING_KEYS``) on any
        scheduler with the same ``chunk_size``. Across chunk sizes, allocators whose
        solver warm-starts from the previous call (``qp``) may differ in the last
        digits (solver tolerance); ``lp``, ``pinv`` and ``nullspace`` do not.

    Raises
    ------
    OptionError
        More than ``MAX_RUNS`` runs, a bad count, scheduler, allocator or option
        (checked before any run, every allocator built once).
    SchedulerError
        A scheduler address where no Dask scheduler answers.
    Interrupted
        On Ctrl-C (a ``KeyboardInterrupt``); its ``partial`` is the Campaign of the
        runs that finished, ``complete=False``.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario
    >>> c = campaign(default_scenario(duration=1.0), ["lp"], runs=2, progress=False)
    >>> [r.index for r in c.runs], c.complete, c.requested
    ([0, 1], True, 2)
    """
    runs = check_runs(runs)
    chunk_size = parse_positive_int(chunk_size, "chunk_size")
    seed = parse_int(seed, "seed", minimum=0)
    if scenario is None:
        scenario = default_scenario()
    elif not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    dispersions = dispersions or scenario.dispersions or Dispersions()
    if not isinstance(dispersions, Dispersions):
        raise OptionError(f"dispersions: expected Dispersions, found {type(dispersions).__name__}")
    names = allocator_names(allocators, scenario.allocators)
    opts = options_for(names, options, backend=backend, base=scenario.options)
    opts = with_control_period(names, opts, scenario.control_period)
    sched = resolve_scheduler(scheduler)  # a bad address stops here, before any work
    for name in names:  # option values are checked by building, before any run
        build(name, scenario.layout, **opts[name])
    context = (scenario, dispersions, int(seed), opts, controller, compiled)
    results = imap_chunks(
        _chunk_runs,
        _chunks(names, runs, chunk_size),
        scheduler=sched,
        context=context,
        total=runs * len(names),
        weight=lambda c: len(c[1]),
        progress=progress,
        desc="campaign",
        unit="run",
        ordered=False,
    )
    done: list[CampaignRun] = []
    try:
        for chunk in results:
            done.extend(chunk)
    except KeyboardInterrupt as exc:
        results.close()  # shuts down a cluster started for the campaign
        done.extend(getattr(exc, "partial", None) or ())
        partial = _collect(done, names, int(seed), dispersions, runs, complete=False)
        finished = ", ".join(f"{s['allocator']} {s['runs']} of {runs}" for s in partial.summary)
        raise Interrupted(
            f"campaign interrupted: runs finished: {finished}", partial=partial
        ) from None
    return _collect(done, names, int(seed), dispersions, runs, complete=True)


def _collect(
    done: list[CampaignRun],
    names: Sequence[str],
    seed: int,
    dispersions: Dispersions,
    requested: int,
    complete: bool,
) -> Campaign:
    """The Campaign of these runs, allocator-major, runs in index order."""
    order = {name: k for k, name in enumerate(names)}
    flat = tuple(sorted(done, key=lambda r: (order[r.allocator], r.index)))
    return Campaign(flat, summarise(flat, names), seed, dispersions, requested, complete)

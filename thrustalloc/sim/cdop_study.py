r"""The paper's question in closed loop: do smaller active-set CDOPs give smaller errors.

Yue & Duan (2011) show that independent thrust errors of standard deviation
:math:`\sigma` give a wrench error of RMS :math:`\sigma\,\mathrm{CDOP}` of the thrusters
taking part, and propose allocating on the subsets of smallest CDOP. This module asks
whether that carries over to a closed loop: a campaign of :func:`hold_scenario` (holding
an attitude and a position in orbit while every firing carries the paper's additive
error) flown with each allocator of :data:`STUDY_ALLOCATORS`, each run recording its
mean active-set CDOP (``SimResult.mean_cdop``), its final and RMS pointing and
position errors and its fuel; :func:`cdop_statistics` (of
:mod:`thrustalloc.sim.study_stats`) then measures how they go with CDOP.

:func:`cdop_campaign` runs it (in-process or on Dask, through
:func:`~thrustalloc.sim.campaign`), :func:`write_study` and :func:`read_rows` store and
read it, :func:`active_set_parts` splits the CDOP of one recorded run into its torque
and force parts, and :func:`thrustalloc.sim.plots.plot_cdop_errors` draws it.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from thrustalloc.allocation import ACTIVE_RTOL
from thrustalloc.allocators import allocator as build
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import cdop
from thrustalloc.sim.attitude import quat_from_axis_angle
from thrustalloc.sim.body import State
from thrustalloc.sim.campaigns import campaign
from thrustalloc.sim.closed_loop import run
from thrustalloc.sim.controller import Integral
from thrustalloc.sim.dispersions import Dispersions
from thrustalloc.sim.plant import ExecutionErrors, GravityGradient, HillFrame
from thrustalloc.sim.results import SimResult
from thrustalloc.sim.scenario import Scenario, Settling, default_scenario
from thrustalloc.sim.study_stats import METRICS, cdop_statistics
from thrustalloc.subset_search import smallest_cdop_subset

__all__ = [
    "METRICS",
    "STUDY_ALLOCATORS",
    "active_set_parts",
    "baseline_errors",
    "cdop_campaign",
    "cdop_statistics",
    "hold_scenario",
    "read_rows",
    "study_allocators",
    "write_study",
]

#: Allocators of the study: (label, allocator, options); ``subset_size`` of ``pinv`` is
#: turned into the explicit subset by :func:`study_allocators`.
STUDY_ALLOCATORS: tuple[tuple[str, str, Mapping[str, Any]], ...] = (
    ("lp", "lp", {}),
    ("qp", "qp", {}),
    ("nullspace", "nullspace", {}),
    ("pinv", "pinv", {}),
    ("pinv7", "pinv", {"subset_size": 7}),
)

#: Columns of the study's CSV, one row per run.
COLUMNS = (
    "allocator",
    "sigma_N",
    "run",
    "mean_cdop",
    *METRICS,
    "fuel_Ns",
    "out_of_limits_steps",
)


def hold_scenario(sigma: float = 4e-4, duration: float = 300.0) -> Scenario:
    """The study's manoeuvre: hold an attitude and a position in orbit under thrust errors.

    paper16 on the default 50 kg body, at its target from the start (90° about z, 5 m
    above the reference point of a 400 km circular orbit, in its Hill frame), under the
    gravity gradient and the Clohessy-Wiltshire pulls, which the PID controller's
    feed-forward cancels (integral rates 0.01 and 0.005 rad/s), for ``duration`` s
    (default 300 s: some ten correlation times of the attitude loop). Every firing carries
    the paper's additive error of standard deviation ``sigma`` (N; default 1 % of f_max).
    The campaign disperses nothing else, so its runs differ only by their error streams;
    the settling thresholds are wide (10°, 1 m) so that every run counts as settled from
    the start and its RMS errors cover the whole run. Dynamics step 10 ms (the thrust
    is constant over each 0.1 s period).

    Examples
    --------
    >>> sc = hold_scenario()
    >>> sc.orbit.model, sc.errors.sigma, sc.feedforward
    ('cw', 0.0004, True)
    """
    orbit = HillFrame()
    q = quat_from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)
    at = np.array([5.0, 0.0, 0.0])
    return default_scenario(
        name="paper16 hold, execution errors",
        duration=duration,
        dynamics_step=0.01,
        initial=State(at.copy(), np.zeros(3), q, np.zeros(3)),
        target_attitude=q,
        target_position=at,
        orbit=orbit,
        disturbances=(GravityGradient(orbit),),
        errors=ExecutionErrors(sigma=sigma, seed=1),
        integral=Integral(attitude_rate=0.01, position_rate=0.005),
        feedforward=True,
        settling=Settling(attitude_deg=10.0, position_m=1.0),
        dispersions=Dispersions(0.0, 0.0, 0.0, 0.0, 0.0),
    )


def study_allocators(
    layout: ThrusterConfig, variants: Sequence[tuple[str, str, Mapping[str, Any]]] | None = None
) -> list[tuple[str, str, dict[str, Any]]]:
    """The variants with each ``pinv`` ``subset_size`` replaced by its thruster names.

    The smallest-CDOP subset of 7 thrusters of paper16 does not positively span R^6
    (``pinv`` warns of it when given ``subset_size``); the study knows, and names it.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> [v[2] for v in study_allocators(ta.load_config("paper16"))][-1]
    {'subset': ['T1', 'T2', 'T3', 'T5', 'T9', 'T10', 'T11']}
    """
    out = []
    for label, name, options in variants or STUDY_ALLOCATORS:
        opts = dict(options)
        if name == "pinv" and "subset_size" in opts:
            idx = np.sort(smallest_cdop_subset(layout, int(opts.pop("subset_size"))))
            opts["subset"] = [layout.names[i] for i in idx]
        out.append((label, name, opts))
    return out


def cdop_campaign(
    scenario: Scenario | None = None,
    variants: Sequence[tuple[str, str, Mapping[str, Any]]] | None = None,
    *,
    runs: int = 64,
    seed: int = 0,
    scheduler: Any = None,
    chunk_size: int = 4,
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """Fly the campaign with each variant; one row per run (:data:`COLUMNS`).

    Parameters
    ----------
    scenario : Scenario, optional
        Default :func:`hold_scenario`.
    variants : sequence of (label, allocator, options), optional
        Default :data:`STUDY_ALLOCATORS`.
    runs, seed, scheduler, chunk_size, progress
        As in :func:`~thrustalloc.sim.campaign` (the same seed for every variant: run
        ``i`` of each draws the same streams).

    Returns
    -------
    list of dict

    Examples
    --------
    >>> rows = cdop_campaign(hold_scenario(duration=5.0), [("lp", "lp", {})], runs=2)
    >>> [r["run"] for r in rows], rows[0]["mean_cdop"] > 0
    ([0, 1], True)
    """
    sc = scenario or hold_scenario()
    rows = []
    for label, name, opts in study_allocators(sc.layout, variants):
        result = campaign(
            sc,
            [name],
            runs=runs,
            seed=seed,
            options={name: opts},
            scheduler=scheduler,
            chunk_size=chunk_size,
            progress=progress,
        )
        for r in result.runs:
            res = r.results
            row: dict[str, Any] = {"allocator": label, "sigma_N": sc.errors.sigma}
            row["run"] = r.index
            for k in ("mean_cdop", *METRICS, "fuel_Ns"):  # a run that never settled: NaN
                row[k] = math.nan if res[k] is None else res[k]
            row["out_of_limits_steps"] = res["statuses"]["out_of_limits"]
            rows.append(row)
    return rows


def baseline_errors(
    scenario: Scenario | None = None,
    variants: Sequence[tuple[str, str, Mapping[str, Any]]] | None = None,
) -> dict[str, dict[str, float]]:
    """Each variant's errors without execution errors (one run: nothing else is random).

    What an allocator leaves when its thrusters do exactly what they are told: about
    zero for an allocator whose answers are within limits, more for one whose answers
    the plant must clip (``pinv``).

    Examples
    --------
    >>> b = baseline_errors(hold_scenario(duration=5.0), [("lp", "lp", {})])
    >>> b["lp"]["rms_attitude_error_deg"] < 1e-4
    True
    """
    sc = (scenario or hold_scenario()).replace(errors=None)
    out = {}
    for label, name, opts in study_allocators(sc.layout, variants):
        res = run(sc, build(name, sc.layout, **opts)).summary()
        out[label] = {k: res[k] for k in ("mean_cdop", *METRICS)}
        out[label]["out_of_limits_steps"] = res["statuses"]["out_of_limits"]
    return out


def active_set_parts(result: SimResult, layout: ThrusterConfig) -> dict[str, float]:
    r"""Means over the steps of one recorded run: CDOP, its torque and force parts, firing CDOP.

    ``cdop``, ``torque_part`` :math:`\sqrt{\sum_S \lVert a_i\rVert^2}` (m) and
    ``force_part`` :math:`\sqrt{\sum_S \lVert b_i\rVert^2}` of the allocator's active set
    S (at each step :math:`\mathrm{CDOP}^2` is the sum of their squares), ``firing_cdop``
    of the thrusters that really fired (an impulse above ``ACTIVE_RTOL * f_max`` times the
    period: execution errors can cut a command to zero), ``thrusters``, the mean
    size of the active set; and of the wrench error, what the thrusters gave (the layout's
    ``D`` times each period's mean thrust: exact for thrusters as the layout has them)
    less what the controller asked: ``torque_bias`` and ``force_bias``, the norms of its
    mean over the run (N·m, N), and ``torque_spread`` and ``force_spread``, the RMS norms
    of its deviation from that mean.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.sim import run
    >>> sc = hold_scenario(duration=2.0)
    >>> r = run(sc, ta.allocator("lp", sc.layout))
    >>> p = active_set_parts(r, sc.layout)
    >>> bool(np.isclose(p["cdop"], r.mean_cdop)), p["torque_part"] < p["force_part"]
    (True, True)
    """
    rec = result.record
    active = np.abs(rec.thrusts) > ACTIVE_RTOL * layout.f_max
    a2 = np.einsum("ij,ij->j", layout.A, layout.A)
    b2 = np.einsum("ij,ij->j", layout.B, layout.B)
    period = float(rec.time[1] - rec.time[0])
    firing = rec.impulse > ACTIVE_RTOL * layout.f_max * period
    error = (rec.impulse / period) @ layout.D.T - rec.wrench
    bias = error.mean(axis=0)
    square = (error - bias) ** 2
    return {
        "cdop": float(np.mean([cdop(layout, np.flatnonzero(s)) for s in active])),
        "torque_part": float(np.mean(np.sqrt(active @ a2))),
        "force_part": float(np.mean(np.sqrt(active @ b2))),
        "firing_cdop": float(np.mean([cdop(layout, np.flatnonzero(s)) for s in firing])),
        "thrusters": float(active.sum(axis=1).mean()),
        "torque_bias": float(np.linalg.norm(bias[:3])),
        "force_bias": float(np.linalg.norm(bias[3:])),
        "torque_spread": float(np.sqrt(square[:, :3].sum(axis=1).mean())),
        "force_spread": float(np.sqrt(square[:, 3:].sum(axis=1).mean())),
    }


def write_study(
    rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any], folder: str | Path
) -> tuple[Path, Path]:
    """Write ``cdop_closed_loop.csv`` (the runs) and ``cdop_closed_loop.json`` (``summary``).

    Returns
    -------
    tuple of Path
        The CSV and the JSON file.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = folder / "cdop_closed_loop.csv", folder / "cdop_closed_loop.json"
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS), lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: r[k] for k in COLUMNS} for r in rows])
    json_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return csv_path, json_path


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The runs of a study's CSV (:func:`write_study`), numbers as numbers.

    Examples
    --------
    >>> import tempfile
    >>> rows = [{"allocator": "lp", "sigma_N": 4e-4, "run": 0, "mean_cdop": 2.5,
    ...          "fuel_Ns": 1.0, "out_of_limits_steps": 0, **dict.fromkeys(METRICS, 0.1)}]
    >>> csv_path, _ = write_study(rows, {}, tempfile.mkdtemp())
    >>> read_rows(csv_path) == rows
    True
    """
    with Path(path).open(encoding="utf-8", newline="") as fh:
        out = []
        for r in csv.DictReader(fh):
            row: dict[str, Any] = {"allocator": r["allocator"]}
            for k in COLUMNS[1:]:  # the numbers
                row[k] = int(r[k]) if k in ("run", "out_of_limits_steps") else float(r[k])
            out.append(row)
    return out

"""Closed loop: the ``onoff`` allocator against ``lp`` with each pulse mode.

Two manoeuvres: the default scenario of ``thrustalloc simulate`` (paper16, 0.04 N
thrusters, 50 kg body, 90 deg slew about z with 5 m along x, 600 s at 10 Hz) and the
same manoeuvre with a 12-thruster RCS layout (:func:`rcs12`: four quads of three 0.1 N
thrusters, up, down and tangential, on the side edges of a 1 m cube). Minimum on-time
20 ms for every run. Each manoeuvre is flown by

* ``onoff`` (on-times chosen by the allocator; the loop fires them as they are);
* ``lp`` with a :class:`~thrustalloc.pulses.PulseModulator` in each mode (``plain``,
  ``schmitt``, ``remainder``), the same minimum on-time;
* ``lp`` with continuous thrust (no valves), for reference.

Per run: fuel (total impulse, N s), settling time (attitude within 0.5 deg and
position within 5 cm to the end), the pointing error at the end and its RMS over the
last 60 s (deg), the position error at the end (m), valve openings (a pulse that does
not continue one that filled the previous period), and the allocations that were not
``optimal``.

Run: ``python benchmarks/closed_loop_onoff.py [--duration 600] [--write-docs]``.
``--write-docs`` writes the numbers to ``docs/guide/onoff_closed_loop.json``, the
table into ``docs/guide/onoff.md`` (between its ``closed-loop`` markers) and the
figure ``docs/guide/onoff_closed_loop.png``; the page shows nothing else of them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

import thrustalloc as ta
from thrustalloc.sim import Scenario, SimResult, default_scenario, simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pages import markdown_table, write_between

MIN_ON = 0.02
DOCS = Path(__file__).resolve().parents[1] / "docs" / "guide"
MARK_BEGIN = "<!-- closed-loop table: benchmarks/closed_loop_onoff.py --write-docs -->"
MARK_END = "<!-- end of the closed-loop table -->"
COLUMNS = (
    ("layout", "layout"),
    ("run", "allocator"),
    ("fuel_Ns", "fuel (N s)"),
    ("settling_s", "settling (s)"),
    ("final_deg", "final pointing (deg)"),
    ("rms60_deg", "RMS pointing, last 60 s (deg)"),
    ("final_m", "final position (m)"),
    ("openings", "valve openings"),
    ("not_optimal", "not optimal"),
)


def rcs12(f_max: float = 0.1) -> ta.ThrusterConfig:
    """Four quads of three thrusters (up, down, tangential) on the side edges of a 1 m cube."""
    pos, dirs, names = [], [], []
    for q, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        tangent = np.array([-sy, sx, 0.0]) / np.sqrt(2) * (1 if q % 2 == 0 else -1)
        for k, e in enumerate([np.array([0, 0, 1.0]), np.array([0, 0, -1.0]), tangent]):
            pos.append(np.array([sx, sy, 0.0]) * 0.5)
            dirs.append(e)
            names.append(f"Q{q + 1}{'abc'[k]}")
    return ta.ThrusterConfig(
        names=tuple(names), positions=np.array(pos), directions=np.array(dirs), f_max=f_max
    )


def scenarios(duration: float) -> dict[str, Scenario]:
    """The two manoeuvres by layout name."""
    sc = default_scenario(duration=duration)
    return {"paper16": sc, "rcs12": sc.replace(layout=rcs12(), name="rcs12 slew")}


def openings(on_times: np.ndarray, period: float) -> int:
    """Valve openings: pulses that do not continue a pulse that filled the previous period."""
    on = on_times > 0
    full = on_times >= period * (1 - 1e-12)
    carried = np.vstack([np.zeros((1, on.shape[1]), bool), full[:-1]])
    return int(np.count_nonzero(on & ~carried))


def row(layout: str, label: str, r: SimResult, period: float) -> dict[str, Any]:
    """The numbers of one run."""
    rec = r.record
    last = rec.time >= rec.time[-1] - 60.0
    on = rec.on_times
    return {
        "layout": layout,
        "run": label,
        "fuel_Ns": r.fuel_Ns,
        "settling_s": r.settling_time_s,
        "final_deg": r.final_attitude_error_deg,
        "rms60_deg": float(np.sqrt(np.mean(rec.attitude_error_deg[last] ** 2))),
        "final_m": r.final_position_error_m,
        "openings": None if on is None else openings(on, period),
        "not_optimal": sum(v for k, v in r.statuses.items() if k != "optimal"),
        "allocate_us_median": r.allocate_time_us_median,
        "allocate_us_max": r.allocate_time_us_max,
    }


def fly(duration: float) -> tuple[list[dict[str, Any]], dict[str, dict[str, SimResult]]]:
    """Every run of both manoeuvres: the rows and the results (for the figure)."""
    rows, results = [], {}
    for layout, sc in scenarios(duration).items():
        runs: dict[str, SimResult] = {}
        (runs["onoff"],) = simulate(sc, ["onoff"], options={"onoff": {"min_on_time": MIN_ON}})
        for mode in ("plain", "schmitt", "remainder"):
            pulsed = sc.replace(pulses={"mode": mode, "min_on_time": MIN_ON})
            (runs[f"lp + {mode}"],) = simulate(pulsed, ["lp"])
        (runs["lp, continuous (no valves)"],) = simulate(sc, ["lp"])
        for label, r in runs.items():
            rows.append(row(layout, label, r, sc.control_period))
            print(json.dumps(rows[-1]))
        results[layout] = runs
    return rows, results


def _cell(key: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "never" if key == "settling_s" else "-"
    if key in ("layout", "run", "openings", "not_optimal"):
        return str(value)
    if key == "settling_s":
        return f"{value:.1f}"
    return f"{value:.3g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.2e}"


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of ``rows``."""
    return markdown_table(COLUMNS, rows, _cell)


def write_page(page: Path, rows: list[dict[str, Any]]) -> None:
    """Put the table of ``rows`` between the markers of ``page``."""
    write_between(page, MARK_BEGIN, MARK_END, table(rows))


def figure(results: dict[str, dict[str, SimResult]], path: Path) -> None:
    """Pointing error and fuel against time, one column per manoeuvre."""
    from thrustalloc.plots.allocations import require_matplotlib, save_figure

    plt = require_matplotlib()
    fig, axes = plt.subplots(2, len(results), figsize=(11, 6.5), sharex=True, squeeze=False)
    for col, (layout, runs) in enumerate(results.items()):
        top, bottom = axes[0, col], axes[1, col]
        for label, r in runs.items():
            rec = r.record
            style = {"ls": "--", "lw": 2.0} if label == "onoff" else {"lw": 1.0}
            err = np.maximum(rec.attitude_error_deg, 1e-6)
            top.semilogy(rec.time, err, label=label, zorder=3 if style["lw"] > 1 else 2, **style)
            fuel = np.concatenate([[0.0], np.cumsum(rec.impulse.sum(axis=1))])
            bottom.plot(rec.time, fuel, label=label, **style)
        top.axhline(0.5, color="k", ls="--", lw=0.6)
        top.set_title(layout)
        top.set_ylabel("pointing error (deg)")
        bottom.set_ylabel("fuel used (N s)")
        bottom.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    rows, results = fly(args.duration)
    print(table(rows))
    if args.write_docs:
        meta = {"duration_s": args.duration, "min_on_time_s": MIN_ON, "rows": rows}
        (DOCS / "onoff_closed_loop.json").write_text(json.dumps(meta, indent=1) + "\n")
        write_page(DOCS / "onoff.md", rows)
        figure(results, DOCS / "onoff_closed_loop.png")


if __name__ == "__main__":
    main()

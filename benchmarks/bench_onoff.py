"""Time per ``allocate()`` call of the ``onoff`` allocator at 10 Hz (period 0.1 s).

Layouts: paper16 and a random controllable 28-thruster layout. Demands: the slowly
varying trajectory of ``bench_allocators`` (a random walk in thrust space mapped to
attainable demands), ``--calls`` of them (default 10^4). Minimum on-time 20 ms, the
time limit of half the period. Prints, per layout:

* wall time of ``allocate()`` (the answer's own ``solve_time``): median, 99th
  percentile, worst; and the CPU time of the calling thread over the same calls
  (``time.thread_time``), which a shared machine's other processes do not inflate:
  a wall time far above the CPU time is time the process spent waiting for a core;
* branch-and-bound nodes per call (the answer's ``iterations``): median, p99, most;
* which solver answered (``simplex``: the compiled branch and bound; ``highs``:
  HiGHS' MILP; none: ``failed``), the statuses, the largest ``gap`` of an optimal
  answer, and how many optimal answers carry a gap above ``mip_gap`` (must be 0: an
  ``optimal`` status promises a proved gap).

Targets (paper16): median <= 1 ms, worst <= the 100 ms period.

Run: ``python benchmarks/bench_onoff.py [--calls 10000] [--min-on-time 0.02]
[--layouts paper16,random28] [--write-docs]``. ``--write-docs`` writes the numbers, with
the machine's load average before and after the runs, to
``docs/guide/onoff_speed.json`` and their table into ``docs/guide/onoff.md`` (between
its ``speed`` markers); the page shows nothing else of them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

import thrustalloc as ta

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pages import markdown_table, write_between
from bench_allocators import controllable_layout, trajectory_stream

PERIOD = 0.1
DOCS = Path(__file__).resolve().parents[1] / "docs" / "guide"
MARK_BEGIN = "<!-- speed table: benchmarks/bench_onoff.py --write-docs -->"
MARK_END = "<!-- end of the speed table -->"
COLUMNS = (
    ("layout", "layout"),
    ("n", "thrusters"),
    ("median_ms", "median (ms)"),
    ("p99_ms", "p99 (ms)"),
    ("worst_ms", "worst (ms)"),
    ("cpu_median_ms", "CPU median (ms)"),
    ("cpu_p99_ms", "CPU p99 (ms)"),
    ("cpu_worst_ms", "CPU worst (ms)"),
    ("nodes_median", "nodes, median"),
    ("nodes_max", "nodes, most"),
    ("statuses", "statuses"),
    ("above_gap", "optimal above mip_gap"),
)


def layouts() -> dict[str, ta.ThrusterConfig]:
    """The layouts by name."""
    return {"paper16": ta.load_config("paper16"), "random28": controllable_layout(28, 28)}


def run(name: str, cfg: ta.ThrusterConfig, calls: int, t_min: float) -> dict[str, object]:
    """Time ``calls`` trajectory demands on one layout; print and return the numbers."""
    alloc = ta.allocator("onoff", cfg, period=PERIOD, min_on_time=t_min, time_limit=PERIOD / 2)
    W = trajectory_stream(cfg, calls)
    alloc.allocate(W[0])  # first call outside the timing (HiGHS' own start-up)
    wall, cpu, nodes = np.empty(calls), np.empty(calls), np.empty(calls)
    statuses: Counter[str] = Counter()
    by: Counter[str] = Counter()
    worst_gap, broken = 0.0, 0
    for k, w in enumerate(W):
        c0 = time.thread_time()
        a = alloc.allocate(w)
        cpu[k] = time.thread_time() - c0
        wall[k], nodes[k] = a.solve_time, a.iterations
        statuses[a.status.value] += 1
        by[a.backend or "none"] += 1
        if a.status is ta.Status.OPTIMAL:
            worst_gap = max(worst_gap, a.gap)
            broken += not a.gap <= alloc.mip_gap
    ms, cms = wall * 1e3, cpu * 1e3
    out: dict[str, Any] = {
        "layout": name,
        "n": cfg.n,
        "calls": calls,
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "worst_ms": float(ms.max()),
        "cpu_median_ms": float(np.median(cms)),
        "cpu_p99_ms": float(np.percentile(cms, 99)),
        "cpu_worst_ms": float(cms.max()),
        "nodes_median": float(np.median(nodes)),
        "nodes_p99": float(np.percentile(nodes, 99)),
        "nodes_max": int(nodes.max()),
        "statuses": dict(statuses),
        "answered_by": dict(by),
        "largest_optimal_gap": worst_gap,
        "above_gap": broken,
    }
    print(
        f"{name:9s} n={cfg.n:2d}  wall median {out['median_ms']:6.3f} ms  p99 "
        f"{out['p99_ms']:6.2f}  worst {out['worst_ms']:6.2f} | cpu median "
        f"{out['cpu_median_ms']:6.3f} ms  p99 {out['cpu_p99_ms']:6.2f}  worst "
        f"{out['cpu_worst_ms']:6.2f}"
    )
    print(
        f"{'':9s}       nodes median {out['nodes_median']:.0f}  p99 {out['nodes_p99']:.0f}  "
        f"most {out['nodes_max']} | answered by {dict(by)} | statuses {dict(statuses)} | "
        f"largest optimal gap {worst_gap:.1e}, optimal above mip_gap: {broken}"
    )
    return out


def _cell(key: str, value: Any) -> str:
    if key == "statuses":
        return ", ".join(f"{k} {v}" for k, v in sorted(value.items()))
    if key.endswith("_ms"):
        return f"{value:.3f}" if value < 10 else f"{value:.1f}"
    return f"{value:.0f}" if isinstance(value, float) else str(value)


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of ``rows``."""
    return markdown_table(COLUMNS, rows, _cell)


def shown(meta: dict[str, Any]) -> str:
    """What the page shows of a run's numbers ``meta``: the conditions, then the table."""
    calls = meta["rows"][0]["calls"]
    head = (
        f"{calls} trajectory demands per layout, period {meta['period_s']:g} s, minimum "
        f"on-time {meta['min_on_time_s']:g} s, time limit {meta['time_limit_s']:g} s; "
        f"{meta['cores']} cores, load average {meta['load_average_before']:.1f} before "
        f"and {meta['load_average_after']:.1f} after the runs."
    )
    return head + "\n\n" + table(meta["rows"])


def write_page(page: Path, meta: dict[str, Any]) -> None:
    """Put :func:`shown` of ``meta`` between the markers of ``page``."""
    write_between(page, MARK_BEGIN, MARK_END, shown(meta))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10_000)
    parser.add_argument("--min-on-time", type=float, default=0.02)
    parser.add_argument("--layouts", default="paper16,random28")
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    load_before = os.getloadavg()
    print(
        f"onoff: period {PERIOD} s, min_on_time {args.min_on_time} s, time_limit "
        f"{PERIOD / 2} s, {args.calls} trajectory demands per layout; load average "
        f"{load_before[0]:.2f} on {os.cpu_count()} cores"
    )
    known = layouts()
    names = args.layouts.split(",")
    rows = [run(name, known[name], args.calls, args.min_on_time) for name in names]
    load_after = os.getloadavg()
    print(f"load average after: {load_after[0]:.2f}")
    if args.write_docs:
        meta = {
            "period_s": PERIOD,
            "min_on_time_s": args.min_on_time,
            "time_limit_s": PERIOD / 2,
            "cores": os.cpu_count(),
            "machine": platform.machine(),
            "load_average_before": load_before[0],
            "load_average_after": load_after[0],
            "rows": rows,
        }
        (DOCS / "onoff_speed.json").write_text(json.dumps(meta, indent=1) + "\n")
        write_page(DOCS / "onoff.md", meta)


if __name__ == "__main__":
    main()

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
[--layouts paper16,random28]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

import thrustalloc as ta

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_allocators import controllable_layout, trajectory_stream

PERIOD = 0.1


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
    out = {
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "worst_ms": float(ms.max()),
        "cpu_median_ms": float(np.median(cms)),
        "cpu_p99_ms": float(np.percentile(cms, 99)),
        "cpu_worst_ms": float(cms.max()),
        "nodes_median": float(np.median(nodes)),
        "nodes_p99": float(np.percentile(nodes, 99)),
        "nodes_max": int(nodes.max()),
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10_000)
    parser.add_argument("--min-on-time", type=float, default=0.02)
    parser.add_argument("--layouts", default="paper16,random28")
    args = parser.parse_args()
    print(
        f"onoff: period {PERIOD} s, min_on_time {args.min_on_time} s, time_limit "
        f"{PERIOD / 2} s, {args.calls} trajectory demands per layout"
    )
    known = layouts()
    for name in args.layouts.split(","):
        run(name, known[name], args.calls, args.min_on_time)


if __name__ == "__main__":
    main()

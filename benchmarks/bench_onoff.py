"""Time per ``allocate()`` call of the ``onoff`` allocator at 10 Hz (period 0.1 s).

Layouts: paper16 and a random controllable 28-thruster layout. Demands: the slowly
varying trajectory of ``bench_allocators`` (a random walk in thrust space mapped to
attainable demands), ``--calls`` of them (default 10^4). Minimum on-time 20 ms, the
time limit of half the period. Prints, per layout, the median, 99th percentile
and worst wall time of ``allocate()`` (the answer's own ``solve_time``), how many calls
the root LP answered without a MILP, the statuses, and the largest gap.

Targets (paper16): median <= 1 ms, worst <= the 100 ms period.

Run: ``python benchmarks/bench_onoff.py [--calls 10000] [--min-on-time 0.02]``.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

import thrustalloc as ta

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_allocators import controllable_layout, trajectory_stream

PERIOD = 0.1


def run(name: str, cfg: ta.ThrusterConfig, calls: int, t_min: float) -> None:
    alloc = ta.allocator("onoff", cfg, period=PERIOD, min_on_time=t_min, time_limit=PERIOD / 2)
    W = trajectory_stream(cfg, calls)
    alloc.allocate(W[0])  # first call outside the timing (HiGHS' own start-up)
    times = np.empty(calls)
    statuses: Counter[str] = Counter()
    relaxed = 0
    worst_gap = 0.0
    for k, w in enumerate(W):
        a = alloc.allocate(w)
        times[k] = a.solve_time
        statuses[a.status.value] += 1
        relaxed += a.iterations == 0 and a.status is ta.Status.OPTIMAL
        if np.isfinite(a.gap):
            worst_gap = max(worst_gap, a.gap)
    ms = times * 1e3
    print(
        f"{name:9s} n={cfg.n:2d}  median {np.median(ms):7.3f} ms  "
        f"p99 {np.percentile(ms, 99):7.2f} ms  worst {ms.max():7.2f} ms  | "
        f"root LP answered {relaxed / calls:6.1%}  "
        f"statuses {dict(statuses)}  largest gap {worst_gap:.1e}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10_000)
    parser.add_argument("--min-on-time", type=float, default=0.02)
    args = parser.parse_args()
    print(
        f"onoff: period {PERIOD} s, min_on_time {args.min_on_time} s, {args.calls} trajectory "
        "demands per layout"
    )
    run("paper16", ta.load_config("paper16"), args.calls, args.min_on_time)
    run("random28", controllable_layout(28, 28), args.calls, args.min_on_time)


if __name__ == "__main__":
    main()

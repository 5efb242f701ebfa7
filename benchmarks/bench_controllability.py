"""Time the controllability table (paper16) and ``thrustalloc check`` on large layouts.

Run: ``python benchmarks/bench_controllability.py [--repeat 3] [--lp-sample 500]
[--thrusters 24,28,32] [--big 64] [--quick]``.

* paper16: rank, CDOP and positive span of all 65,535 subsets; target under 10 s on a
  2-core machine. The same test by one HiGHS LP per subset is timed on a random sample
  for comparison, and its answers are checked against the fast test on that sample.
* ``thrustalloc check LAYOUT`` on random controllable layouts of 24, 28 and 32
  thrusters, each in a fresh process (wall time, peak resident memory); target: 28
  thrusters <= 5 s. ``--big 64`` adds a 64-thruster layout (7.6 million facets:
  minutes).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _cases import layout_file, measure, scratch

import thrustalloc as ta
from thrustalloc.controllability import controllability_table
from thrustalloc.spanning import positive_span_lp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--config", default="paper16")
    parser.add_argument("--lp-sample", type=int, default=500)
    parser.add_argument("--thrusters", default="24,28,32", help="layout sizes for check")
    parser.add_argument("--big", type=int, default=0, help="also check this many thrusters")
    parser.add_argument("--quick", action="store_true", help="one run, 24 thrusters")
    args = parser.parse_args()
    if args.quick:
        args.repeat, args.lp_sample, args.thrusters, args.big = 1, 100, "24", 0
    config = ta.load_config(args.config)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        table = controllability_table(config)
        times.append(time.perf_counter() - t0)
    total = len(table.masks)
    print(
        f"layout {args.config}: {total} subsets, {int((table.rank == 6).sum())} of rank 6, "
        f"{int(table.positive_span.sum())} positively spanning R^6"
    )
    print(
        f"controllability_table (rank, CDOP, positive span): median "
        f"{statistics.median(times):.3f} s, min {min(times):.3f} s over {args.repeat} runs "
        "(target <= 10 s)"
    )
    rng = np.random.default_rng(0)
    rows = rng.choice(total, size=min(args.lp_sample, total), replace=False)
    t0 = time.perf_counter()
    lp = [positive_span_lp(config, table.members(int(r))) for r in rows]
    per = (time.perf_counter() - t0) / len(rows)
    agree = int(np.sum(np.array(lp) == table.positive_span[rows]))
    print(
        f"one HiGHS LP per subset: {1e6 * per:.0f} us each, i.e. {per * total:.1f} s for all "
        f"{total}; agrees with the fast test on {agree}/{len(rows)} sampled subsets"
    )

    check_large(args.thrusters, args.big)


def check_large(thrusters: str, big: int) -> None:
    from pathlib import Path

    sizes = [int(x) for x in thrusters.split(",") if x] + ([big] if big else [])
    with scratch() as tmp:
        for n in sizes:
            layout = str(layout_file(n, Path(tmp)))
            r = measure(["check", layout, "--quiet"])
            print(
                f"check {n} thrusters: {r['seconds']:.1f} s, peak {r['peak_mb']:.0f} MB "
                f"(in-process{'; target <= 5 s' if n == 28 else ''})"
            )


if __name__ == "__main__":
    main()

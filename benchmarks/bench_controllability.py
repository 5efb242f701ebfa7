"""Time the controllability table: rank, CDOP and positive span of every subset.

Run: ``python benchmarks/bench_controllability.py [--repeat 3] [--lp-sample 500]``.
For paper16 that is 65,535 subsets; the target is under 10 s on a 2-core machine. The
same test by one HiGHS LP per subset is timed on a random sample for comparison, and
its answers are checked against the fast test on that sample.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import thrustalloc as ta
from thrustalloc.diagnostics import controllability_table, positive_span_lp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--config", default="paper16")
    parser.add_argument("--lp-sample", type=int, default=500)
    args = parser.parse_args()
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


if __name__ == "__main__":
    main()

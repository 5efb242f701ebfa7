"""Time the Table 2 enumeration: every subset of paper16, sizes 1-16 (65,535 subsets).

Run: ``python benchmarks/bench_cdop.py [--repeat 5]``. The target is under 2 s.
"""

from __future__ import annotations

import argparse
import statistics
import time
from math import comb

import thrustalloc as ta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--config", default="paper16")
    args = parser.parse_args()
    config = ta.load_config(args.config)
    sizes = range(1, config.n + 1)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        groups = ta.cdop_groups(config, sizes)
        times.append(time.perf_counter() - t0)
    subsets = sum(comb(config.n, k) for k in sizes)
    full_rank = sum(g.subsets for g in groups)
    print(
        f"layout {args.config}: {subsets} subsets, {full_rank} of rank 6, "
        f"{len(groups)} distinct (size, CDOP) groups"
    )
    print(
        f"cdop_groups sizes 1-{config.n}: median {statistics.median(times):.3f} s, "
        f"min {min(times):.3f} s over {args.repeat} runs (target < 2 s)"
    )


if __name__ == "__main__":
    main()

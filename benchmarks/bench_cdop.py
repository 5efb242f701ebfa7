"""Time the Table 2 enumeration: paper16 in full, and large random layouts in a subprocess each.

Run: ``python benchmarks/bench_cdop.py [--repeat 5] [--thrusters 24,28,32] [--sizes 7-9]
[--dask 28] [--controllable] [--quick]``.

* paper16, every subset of sizes 1-16 (65,535 subsets): target under 2 s.
* ``thrustalloc cdop LAYOUT --sizes 7-9`` on random controllable layouts of 24, 28 and 32
  thrusters, each in a fresh process (wall time and peak resident memory of that
  process, output written to a file). Targets: 28 thrusters <= 60 s and <= 1 GB; 32
  thrusters within 1 GB.
* ``--dask 28``: the same command on 28 thrusters in-process and with
  ``--scheduler local:2`` (a LocalCluster of 2 workers, started and closed by the
  command, its start-up included), one after the other in the same run; target >= 1.6x.

The machine's load matters: run it when the machine is otherwise idle for clean numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time
from math import comb

from _cases import layout_file, measure, scratch

import thrustalloc as ta


def paper16(repeat: int) -> None:
    config = ta.load_config("paper16")
    sizes = range(1, config.n + 1)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        groups = ta.cdop_groups(config, sizes)
        times.append(time.perf_counter() - t0)
    subsets = sum(comb(config.n, k) for k in sizes)
    full_rank = sum(g.subsets for g in groups)
    print(
        f"paper16: {subsets} subsets, {full_rank} of rank 6, {len(groups)} distinct "
        f"(size, CDOP) groups; cdop_groups sizes 1-16: median "
        f"{statistics.median(times):.3f} s, min {min(times):.3f} s over {repeat} runs "
        "(target < 2 s)"
    )


def _sizes(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--thrusters", default="24,28,32", help="layout sizes, comma list")
    parser.add_argument("--sizes", default="7-9")
    parser.add_argument(
        "--dask", type=int, default=28, help="layout size of the Dask ratio (0: skip)"
    )
    parser.add_argument("--controllable", action="store_true", help="also cdop --controllable")
    parser.add_argument("--quick", action="store_true", help="paper16, 24 thrusters, sizes 7-8")
    args = parser.parse_args()
    if args.quick:
        args.repeat, args.thrusters, args.sizes, args.dask = 1, "24", "7-8", 0
    paper16(args.repeat)
    with scratch() as tmp:
        from pathlib import Path

        folder = Path(tmp)
        out = str(folder / "out.csv")
        modes = [[]] + ([["--controllable"]] if args.controllable else [])
        for n in [int(x) for x in args.thrusters.split(",") if x]:
            layout = str(layout_file(n, folder))
            subsets = sum(comb(n, k) for k in _sizes(args.sizes))
            for mode in modes:
                argv = ["cdop", layout, "--sizes", args.sizes, *mode, "--format", "csv"]
                r = measure([*argv, "--output", out, "--quiet"])
                rows = sum(1 for _ in open(out)) - 1
                print(
                    f"cdop {n} thrusters --sizes {args.sizes} {' '.join(mode)}: "
                    f"{subsets:,} subsets, {rows:,} groups: {r['seconds']:.1f} s, "
                    f"peak {r['peak_mb']:.0f} MB (in-process)"
                )
        if args.dask:
            n = args.dask
            layout = str(layout_file(n, folder))
            for mode in modes:
                argv = ["cdop", layout, "--sizes", args.sizes, *mode, "--format", "csv"]
                here = measure([*argv, "--output", out, "--quiet"])
                there = measure([*argv, "--output", out, "--quiet", "--scheduler", "local:2"])
                print(
                    f"cdop {n} thrusters --sizes {args.sizes} {' '.join(mode)}: in-process "
                    f"{here['seconds']:.1f} s ({here['cpu_s']:.1f} s CPU), LocalCluster of 2 "
                    f"workers {there['seconds']:.1f} s ({there['cpu_s']:.1f} s CPU, all "
                    f"processes; start-up included): {here['seconds'] / there['seconds']:.2f}x "
                    "(target >= 1.6x; wall time less than CPU time / 2 needs two idle cores)"
                )


if __name__ == "__main__":
    main()

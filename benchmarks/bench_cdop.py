"""Time ``thrustalloc cdop``: paper16 in full, and random layouts in every format, each alone.

Run: ``python benchmarks/bench_cdop.py [--repeat 5] [--thrusters 24,28,32] [--sizes 7-9]
[--formats table,json,csv] [--dask 28] [--controllable] [--quick]``.

* paper16, every subset of sizes 1-16 (65,535 subsets): the grouped table
  (``ta.cdop_groups``) and the summary (``ta.cdop_summary``); target under 2 s.
* ``thrustalloc cdop LAYOUT --sizes 7-9 --format F --output FILE`` on random
  controllable layouts of 24, 28 and 32 thrusters, each in a fresh process (wall time,
  CPU time and peak resident memory of that process). Targets: 28 thrusters <= 60 s
  and <= 1 GB in every format.
* ``--dask 28``: ``cdop`` (JSON) and ``check`` on 28 thrusters in-process and with
  ``--scheduler local:2`` (a LocalCluster of 2 workers, started and closed by the
  command, its start-up included), one after the other in the same run; target >= 1.6x.
  The cores this session gets with 1 and with 2 busy processes are measured before and
  after: on a shared machine Linux shares the CPU between sessions, not processes, and
  their ratio bounds what two workers can give. The outputs of both are compared, and
  the least a LocalCluster of 2 costs a fresh process (importing Dask, starting it,
  closing it) is measured after. ``--repeat 0 --thrusters ""`` runs this part alone.

The machine's load matters: run it when the machine is otherwise idle for clean numbers.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from math import comb
from pathlib import Path

from _cases import cluster_floor, cores_available, layout_file, measure, scratch

import thrustalloc as ta


def paper16(repeat: int) -> None:
    config = ta.load_config("paper16")
    sizes = range(1, config.n + 1)
    for name, fn in (("cdop_groups", ta.cdop_groups), ("cdop_summary", ta.cdop_summary)):
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn(config, sizes)
            times.append(time.perf_counter() - t0)
        print(
            f"paper16, sizes 1-16 ({sum(comb(16, k) for k in sizes):,} subsets): {name} "
            f"median {statistics.median(times):.3f} s, min {min(times):.3f} s over {repeat} "
            "runs (target < 2 s)"
        )


def _sizes(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def share() -> float:
    one, two = cores_available()
    print(
        f"  this session gets {one:.2f} cores with 1 busy process, {two:.2f} with 2 "
        f"(load average {' '.join(f'{x:.1f}' for x in os.getloadavg())})"
    )
    return two / one


def sweeps(args: argparse.Namespace, folder: Path) -> dict[tuple[int, str], dict]:
    found = {}
    modes = [[]] + ([["--controllable"]] if args.controllable else [])
    for n in [int(x) for x in args.thrusters.split(",") if x]:
        layout = str(layout_file(n, folder))
        subsets = sum(comb(n, k) for k in _sizes(args.sizes))
        for mode in modes:
            for fmt in args.formats.split(","):
                out = str(folder / f"out.{fmt}")
                argv = ["cdop", layout, "--sizes", args.sizes, *mode, "--format", fmt]
                r = measure([*argv, "--output", out, "--quiet"])
                found[(n, fmt + " ".join(mode))] = r
                print(
                    f"cdop {n} thrusters --sizes {args.sizes} {' '.join(mode)} --format {fmt}: "
                    f"{subsets:,} subsets: {r['seconds']:.1f} s ({r['cpu_s']:.1f} s CPU), "
                    f"peak {r['peak_mb']:.0f} MB, output {os.path.getsize(out) / 1e3:.0f} kB"
                )
    return found


def dask(n: int, sizes: str, folder: Path) -> dict[str, float]:
    layout = str(layout_file(n, folder))
    print(f"--dask {n}: in-process against --scheduler local:2 (start-up included)")
    bound = share()
    ratios = {}
    for name, argv in (
        ("cdop", ["cdop", layout, "--sizes", sizes, "--format", "json"]),
        ("check", ["check", layout, "--format", "json"]),
    ):
        here = measure([*argv, "--output", str(folder / "here.json"), "--quiet"])
        there = measure(
            [*argv, "--output", str(folder / "there.json"), "--quiet", "--scheduler", "local:2"]
        )
        same = (folder / "here.json").read_bytes() == (folder / "there.json").read_bytes()
        ratios[name] = here["seconds"] / there["seconds"]
        print(
            f"  {name} {n} thrusters: in-process {here['seconds']:.2f} s ({here['cpu_s']:.1f} s "
            f"CPU), local:2 {there['seconds']:.2f} s ({there['cpu_s']:.1f} s CPU, all "
            f"processes): {ratios[name]:.2f}x (target >= 1.6x); same output: {same}"
        )
    floor = cluster_floor()
    print(
        f"  a LocalCluster of 2 in a fresh process: import Dask {floor['import']:.2f} s, "
        f"start {floor['start']:.2f} s, close {floor['close']:.2f} s"
    )
    ratios["bound"] = min(bound, share())
    return ratios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--thrusters", default="24,28,32", help="layout sizes, comma list")
    parser.add_argument("--sizes", default="7-9")
    parser.add_argument("--formats", default="table,json,csv")
    parser.add_argument(
        "--dask", type=int, default=28, help="layout size of the Dask ratio (0: skip)"
    )
    parser.add_argument("--controllable", action="store_true", help="also cdop --controllable")
    parser.add_argument("--quick", action="store_true", help="paper16, 24 thrusters, sizes 7-8")
    args = parser.parse_args()
    if args.quick:
        args.repeat, args.thrusters, args.sizes, args.dask = 1, "24", "7-8", 0
    if args.repeat:
        paper16(args.repeat)
    with scratch() as tmp:
        folder = Path(tmp)
        found = sweeps(args, folder)
        ratios = dask(args.dask, args.sizes, folder) if args.dask else {}
    print()
    print("| what | before | now | goal |")
    print("|---|---|---|---|")
    if found:
        n = 28 if any(k[0] == 28 for k in found) else max(k[0] for k in found)
        cells = ", ".join(
            f"{fmt} {r['seconds']:.1f} s / {r['peak_mb']:.0f} MB"
            for (m, fmt), r in found.items()
            if m == n
        )
        before = "328 s (`--format json`)" if (n, args.sizes) == (28, "7-9") else "-"
        print(
            f"| `cdop --sizes {args.sizes}`, random {n} thrusters | {before} | {cells} | "
            "<= 60 s and <= 1 GB in every format |"
        )
    if ratios:
        print(
            f"| `cdop` / `check`, {args.dask} thrusters, LocalCluster of 2 workers | - | "
            f"{ratios['cdop']:.2f}x / {ratios['check']:.2f}x in-process, start-up included "
            f"(the machine allowed {ratios['bound']:.2f}x) | >= 1.6x |"
        )


if __name__ == "__main__":
    main()

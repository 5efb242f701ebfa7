"""A campaign of closed-loop runs: Dask LocalCluster of 2 workers against in-process.

Target (issue "Speed that scales"): 64 runs of the default manoeuvre, a LocalCluster
of 2 workers at least 1.6x faster than in-process, with the same records. The cluster
is started (and its workers load the kernel) before the clock starts; its start-up time
is printed separately. On a machine shared with other work the ratio says more about
the load than about the code: the load average is printed with it.

    python benchmarks/bench_campaign.py [--runs 64] [--workers 2] [--allocator lp] [--quick]
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--allocator", default="lp")
    ap.add_argument("--chunk-size", type=int, default=4)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--quick", action="store_true", help="16 runs of 120 s")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.duration = 16, 120.0
    from distributed import Client, LocalCluster

    from thrustalloc.sim import campaign, default_scenario

    sc = default_scenario(duration=args.duration)
    kw = {"runs": args.runs, "seed": 0, "chunk_size": args.chunk_size, "progress": False}
    campaign(default_scenario(duration=0.1), [args.allocator], runs=1)  # load the kernel
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    t0 = time.perf_counter()
    here = campaign(sc, [args.allocator], **kw)
    t_here = time.perf_counter() - t0

    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = Client(cluster)
    campaign(default_scenario(duration=0.1), [args.allocator], runs=args.workers,
             chunk_size=1, scheduler=client, progress=False)  # fmt: skip
    t_start = time.perf_counter() - t0
    t0 = time.perf_counter()
    there = campaign(sc, [args.allocator], scheduler=client, **kw)
    t_there = time.perf_counter() - t0
    client.close()
    cluster.close()

    same = here.records(timings=False) == there.records(timings=False)
    print(
        f"{args.runs} runs of {args.duration:g} s, {args.allocator}, chunks of {args.chunk_size}"
    )
    print(f"in-process:            {t_here:7.1f} s")
    print(f"LocalCluster {args.workers} workers: {t_there:7.1f} s  "
          f"(start-up {t_start:.1f} s, not included)")  # fmt: skip
    print(f"speed-up: {t_here / t_there:.2f}x; same records: {same}")
    per_here = sum(r.results["run_time_s"] for r in here.runs) / args.runs
    per_there = sum(r.results["run_time_s"] for r in there.runs) / args.runs
    print(f"mean wall time of one run: {per_here:.2f} s in-process, {per_there:.2f} s on a worker")
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"on {os.cpu_count()} cores")  # fmt: skip


if __name__ == "__main__":
    main()

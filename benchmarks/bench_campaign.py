"""A campaign of closed-loop runs: a LocalCluster of 2 workers against in-process.

Two parts, each case in a fresh Python process:

1. Where a run's time goes (``--no-causes`` skips it): ``--per-worker`` runs of the
   default 600 s manoeuvre with ``lp`` in-process, then on each worker of a 2-worker
   LocalCluster started (a) with Dask's defaults (workers spawned as fresh
   interpreters, Dask's statistical profiler on, its ``MALLOC_TRIM_THRESHOLD_``) and
   (b) by :func:`thrustalloc.local_cluster.start_local_cluster` (workers forked from a
   warm forkserver, profiler off, no trim threshold). For each: the cluster's start-up
   (until a first tiny campaign has run on every worker: imports and numba kernels
   loaded), the wall and CPU seconds of one run (CPU of the task's thread and of the
   worker's whole process), and the worker's BLAS and OpenMP thread settings.
2. The target: ``thrustalloc simulate --allocators lp --runs 64`` in-process and with
   ``--scheduler local:2``, each from a fresh process to its output file, start-up
   included; the records are compared (but for the wall-clock keys). Target >= 1.6x.

The machine is shared: the load average is printed, and the CPU seconds of every
process beside the wall time, so a ratio can be read against the load.

    python benchmarks/bench_campaign.py [--runs 64] [--chunk-size 4] [--per-worker 4]
                                        [--duration 600] [--quick] [--no-causes]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from _cases import cores_available, measure, scratch

# One case of part 1, run as ``python -c CHILD MODE RUNS DURATION``.
CHILD = r"""
import json, os, sys, time
import numpy as np

def runs(args):
    count, duration, first = args
    import psutil
    from thrustalloc.allocators.selection import options_for
    from thrustalloc.sim import default_scenario
    from thrustalloc.sim.campaigns import _chunk_runs
    from thrustalloc.sim.dispersions import Dispersions
    sc = default_scenario(duration=duration)
    ctx = (sc, Dispersions(), 0, options_for(["lp"], None, base=sc.options), None, True)
    _chunk_runs(ctx, ("lp", (0,)))
    out = []
    for i in range(first, first + count):
        w, t, p = time.perf_counter(), time.thread_time(), time.process_time()
        _chunk_runs(ctx, ("lp", (i,)))
        out.append((time.perf_counter() - w, time.thread_time() - t, time.process_time() - p))
    env = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                          "MALLOC_TRIM_THRESHOLD_")}
    return out, psutil.Process().num_threads(), env

def main():
    mode, count, duration = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    if mode == "in-process":
        out, threads, env = runs((count, duration, 1))
        print(json.dumps({"runs": out, "threads": threads, "env": env, "start": 0.0}))
        return
    import logging
    from distributed import Client, LocalCluster
    from thrustalloc.local_cluster import start_local_cluster
    from thrustalloc.sim import campaign, default_scenario
    t0 = time.perf_counter()
    if mode == "dask-defaults":
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    else:
        cluster = start_local_cluster(2)
    client = Client(cluster)
    campaign(default_scenario(duration=0.1), ["lp"], runs=2, chunk_size=1, scheduler=client,
             progress=False)
    start = time.perf_counter() - t0
    workers = list(client.scheduler_info()["workers"])
    futures = [client.submit(runs, (count, duration, 1 + 1000 * j), workers=[w], pure=False)
               for j, w in enumerate(workers)]
    res = client.gather(futures)
    t1 = time.perf_counter()
    client.close()
    cluster.close()
    print(json.dumps({"runs": [r for part in res for r in part[0]], "threads": res[0][1],
                      "env": res[0][2], "start": start, "close": time.perf_counter() - t1}))

if __name__ == "__main__":
    main()
"""


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def share() -> float:
    """Print the cores this session gets with 1 and 2 busy processes; return the bound."""
    one, two = cores_available()
    print(
        f"   this session gets {one:.2f} cores with 1 busy process, {two:.2f} with 2: "
        f"no 2-worker speed-up beyond {two / one:.2f}x now (load average {load()})"
    )
    return two / one


def causes(per_worker: int, duration: float) -> dict[str, dict]:
    """Part 1: one run's wall and CPU time in-process and on workers of two clusters."""
    print(f"1. one run of {duration:g} s (lp): {per_worker} runs in-process, "
          f"{per_worker} on each of 2 workers")  # fmt: skip
    share()
    found = {}
    for mode in ("in-process", "dask-defaults", "thrustalloc"):
        out = subprocess.run(
            [sys.executable, "-c", CHILD, mode, str(per_worker), str(duration)],
            capture_output=True,
            text=True,
            check=False,
        )
        if out.returncode != 0:
            raise RuntimeError(f"{mode} failed:\n{out.stderr}")
        r = json.loads(out.stdout.strip().splitlines()[-1])
        n = len(r["runs"])
        wall, task, proc = (sum(x[i] for x in r["runs"]) / n for i in range(3))
        found[mode] = {"wall": wall, "task": task, "proc": proc}
        extra = (
            ""
            if mode == "in-process"
            else f"; start-up {r['start']:.1f} s, close {r['close']:.1f} s"
        )
        print(
            f"   {mode:14s} a run: {wall:.2f} s wall, CPU {task:.2f} s in the task's thread, "
            f"{proc:.2f} s in its process ({r['threads']} threads, "
            f"OMP/OPENBLAS threads {r['env']['OMP_NUM_THREADS']}/"
            f"{r['env']['OPENBLAS_NUM_THREADS']}, MALLOC_TRIM_THRESHOLD_ "
            f"{r['env']['MALLOC_TRIM_THRESHOLD_']}){extra}"
        )
    share()
    return found


def target(runs: int, chunk: int, duration: float) -> dict:
    """Part 2: the CLI campaign in-process and on local:2, each from a fresh process."""
    scenario = None
    with scratch() as tmp:
        folder = Path(tmp)
        argv = ["simulate", "--allocators", "lp", "--runs", str(runs), "--chunk-size",
                str(chunk), "--quiet", "--format", "json"]  # fmt: skip
        if duration != 600.0:
            scenario = folder / "scenario.toml"
            scenario.write_text(f"duration = {duration}\n", encoding="utf-8")
            argv.insert(1, str(scenario))
        print(f"2. thrustalloc {' '.join(argv)} [--scheduler local:2]")
        bound = share()
        here = measure([*argv, "--output", str(folder / "here.json")])
        there = measure([*argv, "--output", str(folder / "there.json"), "--scheduler", "local:2"])
        a = json.loads((folder / "here.json").read_text())["runs"]
        b = json.loads((folder / "there.json").read_text())["runs"]
    timing = ("allocate_time_us_median", "allocate_time_us_max", "run_time_s")

    def strip(rows: list[dict]) -> list[dict]:
        return [{k: v for k, v in r.items() if k not in timing} for r in rows]

    same = strip(a) == strip(b)
    per_here = sum(r["run_time_s"] for r in a) / len(a)
    per_there = sum(r["run_time_s"] for r in b) / len(b)
    ratio = here["seconds"] / there["seconds"]
    print(f"   in-process:        {here['seconds']:6.1f} s wall, {here['cpu_s']:6.1f} s CPU")
    print(
        f"   local:2 (start-up included): {there['seconds']:6.1f} s wall, "
        f"{there['cpu_s']:6.1f} s CPU (every process)"
    )
    print(f"   speed-up {ratio:.2f}x; same records: {same}")
    print(f"   mean wall time of one run: {per_here:.2f} s in-process, {per_there:.2f} s on a "
          "worker")  # fmt: skip
    bound = min(bound, share())
    return {"ratio": ratio, "here": per_here, "there": per_there, "same": same, "bound": bound}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--chunk-size", type=int, default=4)
    ap.add_argument("--per-worker", type=int, default=4, help="runs per case in part 1")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--no-causes", action="store_true", help="skip part 1")
    ap.add_argument("--quick", action="store_true", help="16 runs of 120 s, 2 per case")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.duration, args.per_worker = 16, 120.0, 2
    if not args.no_causes:
        causes(args.per_worker, args.duration)
    t = target(args.runs, args.chunk_size, args.duration)
    print()
    print("| what | before | now | goal |")
    print("|---|---|---|---|")
    print(
        f"| {args.runs}-run campaign, LocalCluster of 2 workers | 1.32x in-process (a run: 1.23 s "
        f"on a worker, 0.83 s in-process) | {t['ratio']:.2f}x, start-up included (a run: "
        f"{t['there']:.2f} s on a worker, {t['here']:.2f} s in-process; the machine allowed "
        f"{t['bound']:.2f}x) | >= 1.6x |"
    )


if __name__ == "__main__":
    main()

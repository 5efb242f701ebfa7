"""The generated C allocator: time per call, worst case, memory and code size.

For paper16 and random controllable layouts of 28 and 64 thrusters it generates the C
pair (``thrustalloc.flight``) and a timing harness into a temporary folder, compiles them
with ``-O2`` and runs, for each demand stream, ``--calls`` calls (10^6 by default) timed
with ``clock_gettime`` around the whole pass (best mean of ``--repeat`` passes, each from
a fresh state), then a pass timing every call (median, 99th percentile, largest; these
include the ~20 ns of the clock reads):

* ``trajectory``: the slow random walk of attainable demands of bench_allocators (a
  control loop's demands; the warm start helps);
* ``random``: independent demands, 80 % attainable, 20 % out of reach (bench_allocators).

In the same run, for comparison: the library's own ``lp`` allocator per ``allocate()``
call (median of ``--py-calls`` calls) and raw ``daqp.Model`` update+solve of the ``qp``
problem (bench_allocators' ``raw_daqp``). Then a fuzz run (``thrustalloc.flight.fuzz``,
``--fuzz-calls`` calls of every kind of demand under random limits) for the worst case:
most pivots in one call against the header's bound, and the slowest call re-timed from
its own saved state (least of 200 runs, so the machine's other load does not count), and
``--sanitized-calls`` calls of the same fuzz under ``-fsanitize=address,undefined``.
Last, ``sizeof(prefix_state)`` and the ``-Os`` object size (``size``: text holds the
code and the ``static const`` layout data).

Targets: paper16 trajectory <= 1 us a call, random <= 2 us; 64 thrusters <= 4x paper16.

Run: ``python benchmarks/bench_flight.py [--calls 1000000] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import thrustalloc as ta
from thrustalloc.flight.compiler import STRICT_FLAGS, compile_c, require_compiler
from thrustalloc.flight.fuzz import run_fuzz
from thrustalloc.flight.generate import flight_data
from thrustalloc.flight.render import render
from thrustalloc.spanning import positive_span_lp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_allocators import median_us, random_stream, raw_daqp, trajectory_stream

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "bench.h"

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

static double cpu_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    static bench_state s;
    double x[BENCH_N], best = 1e300, best_cpu = 1e300, *w, *t, pivots = 0.0;
    long k, calls, r, repeat = atol(argv[2]), counts[3] = {0, 0, 0};
    FILE *f = argc == 3 ? fopen(argv[1], "rb") : NULL;
    if (!f) {
        return 2;
    }
    fseek(f, 0, SEEK_END);
    calls = ftell(f) / (long)(6 * sizeof(double));
    fseek(f, 0, SEEK_SET);
    w = malloc((size_t)calls * 6 * sizeof(double));
    t = malloc((size_t)calls * sizeof(double));
    if (fread(w, sizeof(double), (size_t)calls * 6, f) != (size_t)calls * 6) {
        return 1;
    }
    fclose(f);
    for (r = 0; r < repeat; r++) {
        double t0, t1, c0, c1;
        bench_init(&s);
        t0 = now_ns();
        c0 = cpu_ns();
        for (k = 0; k < calls; k++) {
            counts[bench_allocate(&s, w + 6 * k, x)] += r == 0;
        }
        c1 = cpu_ns();
        t1 = now_ns();
        best = (t1 - t0) / (double)calls < best ? (t1 - t0) / (double)calls : best;
        best_cpu = (c1 - c0) / (double)calls < best_cpu ? (c1 - c0) / (double)calls : best_cpu;
    }
    bench_init(&s);
    for (k = 0; k < calls; k++) {
        double t0 = now_ns();
        bench_allocate(&s, w + 6 * k, x);
        t[k] = now_ns() - t0;
        pivots += s.iterations;
    }
    qsort(t, (size_t)calls, sizeof(double), cmp);
    printf("{\"mean_ns\": %.1f, \"cpu_ns\": %.1f, \"p50_ns\": %.0f, ",
           best, best_cpu, t[calls / 2]);
    printf("\"p99_ns\": %.0f, \"max_ns\": %.0f, ", t[calls - calls / 100], t[calls - 1]);
    printf("\"optimal\": %ld, \"saturated\": %ld, \"failed\": %ld, ",
           counts[0], counts[1], counts[2]);
    printf("\"pivots\": %.3f, ", pivots / (double)calls);
    printf("\"state_bytes\": %lu}\n", (unsigned long)sizeof(bench_state));
    free(w);
    free(t);
    return 0;
}
"""


def controllable_layout(n: int, seed: int) -> ta.ThrusterConfig:
    """A random layout of ``n`` thrusters that positively spans R^6 (f_max 1 N)."""
    rng = np.random.default_rng(seed)
    while True:
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        cfg = ta.ThrusterConfig(
            names=tuple(f"R{i}" for i in range(n)),
            positions=rng.uniform(-1, 1, size=(n, 3)),
            directions=dirs,
            f_max=1.0,
        )
        if positive_span_lp(cfg):
            return cfg


def build(config: ta.ThrusterConfig, folder: Path) -> tuple[Path, dict[str, int]]:
    """The timing program of ``config`` and the -Os size of the allocator's object."""
    header, source = render(flight_data(config), "bench")
    (folder / "bench.h").write_text(header)
    (folder / "bench.c").write_text(source)
    (folder / "harness.c").write_text(HARNESS)
    program = folder / "bench"
    compile_c([folder / "bench.c", folder / "harness.c"], program, (*STRICT_FLAGS, "-O2"))
    sizes = {}
    for opt in ("-Os", "-O2"):
        obj = folder / f"bench{opt}.o"
        compile_c([folder / "bench.c"], obj, (*STRICT_FLAGS, opt, "-c"))
        out = subprocess.run(["size", str(obj)], capture_output=True, text=True, check=True)
        text, data, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
        sizes[opt] = text + data + bss
    return program, sizes


def time_stream(program: Path, stream: np.ndarray, folder: Path, repeat: int) -> dict:
    path = folder / "stream.bin"
    np.ascontiguousarray(stream, dtype=np.float64).tofile(path)
    out = subprocess.run(
        [str(program), str(path), str(repeat)], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--calls", type=int, default=1_000_000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--py-calls", type=int, default=3000)
    p.add_argument("--fuzz-calls", type=int, default=1_000_000)
    p.add_argument("--sanitized-calls", type=int, default=1_000_000)
    p.add_argument("--quick", action="store_true", help="10^5 calls, smaller fuzz runs")
    args = p.parse_args()
    if args.quick:
        args.calls, args.fuzz_calls, args.sanitized_calls = 100_000, 100_000, 20_000
    cc = require_compiler()
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    print(f"C compiler: {cc} ({version.splitlines()[0]}); {args.calls} calls per stream")
    layouts = {
        16: ta.load_config("paper16"),
        28: controllable_layout(28, 28),
        64: controllable_layout(64, 64),
    }
    rows = {}
    for n, cfg in layouts.items():
        t0 = time.perf_counter()
        streams = {
            "trajectory": trajectory_stream(cfg, args.calls),
            "random": random_stream(cfg, args.calls),
        }
        made = time.perf_counter() - t0
        with tempfile.TemporaryDirectory(prefix="thrustalloc-bench-flight-") as tmp:
            folder = Path(tmp)
            program, sizes = build(cfg, folder)
            c = {s: time_stream(program, w, folder, args.repeat) for s, w in streams.items()}
        lp = ta.allocator("lp", cfg)
        daqp = raw_daqp(cfg)
        py = {
            s: median_us(lp.allocate, w[: args.py_calls], args.repeat) for s, w in streams.items()
        }
        dq = {s: median_us(daqp, w[: args.py_calls], args.repeat) for s, w in streams.items()}
        fuzz = run_fuzz(cfg, args.fuzz_calls, sanitize=False, retime=True)
        san = run_fuzz(cfg, args.sanitized_calls, sanitize=True, seed=7)
        rows[n] = (c, py, dq, sizes, fuzz, san)
        print(f"  {n} thrusters measured (streams made in {made:.0f} s)", flush=True)
    print(
        f"\nper call, microseconds: C cpu = generated code (-O2), best mean of {args.repeat} "
        f"passes of {args.calls} calls in process CPU time (CLOCK_PROCESS_CPUTIME_ID: time "
        "the process was descheduled by the machine's other load does not count), C wall = "
        "the same passes in CLOCK_MONOTONIC; p50 / p99 / max of a pass timed call by call "
        f"(wall); lp = the library's allocate(), daqp = raw daqp.Model (median of "
        f"{args.py_calls}); x p16 = C cpu over paper16's; pivots = simplex pivots a call, "
        "over the three LPs (the per-call pass)"
    )
    print(
        f"{'n':>3s} {'stream':>10s} {'C cpu':>7s} {'C wall':>7s} {'p50':>6s} {'p99':>6s} "
        f"{'max':>8s} {'lp':>6s} {'daqp':>6s} {'lp/C':>5s} {'x p16':>6s} {'pivots':>6s}  "
        "opt/sat/failed"
    )
    for n, (c, py, dq, *_rest) in rows.items():
        for s in ("trajectory", "random"):
            r = c[s]
            ratio = r["cpu_ns"] / rows[16][0][s]["cpu_ns"]
            print(
                f"{n:3d} {s:>10s} {r['cpu_ns'] / 1e3:7.3f} {r['mean_ns'] / 1e3:7.3f} "
                f"{r['p50_ns'] / 1e3:6.2f} {r['p99_ns'] / 1e3:6.2f} {r['max_ns'] / 1e3:8.1f} "
                f"{py[s]:6.1f} {dq[s]:6.1f} {py[s] * 1e3 / r['cpu_ns']:5.0f} {ratio:6.2f} "
                f"{r['pivots']:6.2f}  {r['optimal']}/{r['saturated']}/{r['failed']}"
            )
    print(
        f"\nworst case over {args.fuzz_calls} fuzzed calls (-O2; every kind of demand, random "
        "limits), and the same fuzz under -fsanitize=address,undefined "
        f"({args.sanitized_calls} calls)"
    )
    print(
        f"{'n':>3s} {'max pivots':>10s} {'bound':>6s} {'at bound':>8s} {'worst us':>9s} "
        f"{'mean us':>8s} {'failed':>7s} {'of finite':>9s} {'bad':>4s} "
        f"{'sanitized: rc':>13s} {'reports':>7s} {'bad':>4s}"
    )
    for n, (*_c, fuzz, san) in rows.items():
        f, s = fuzz.counts, san.counts
        reports = san.stderr.count("runtime error") + san.stderr.count("ERROR: AddressSanitizer")
        print(
            f"{n:3d} {f['max_iterations']:10.0f} {f['bound']:6.0f} {f['at_bound']:8.0f} "
            f"{f['worst_ns'] / 1e3:9.1f} {f['mean_ns'] / 1e3:8.2f} {f['failed']:7.0f} "
            f"{f['failed_finite']:9.0f} {f['bad']:4.0f} {san.returncode:13d} {reports:7d} "
            f"{s.get('bad', -1):4.0f}"
        )
    print("\nfootprint: sizeof(prefix_state) and object size (text + data + bss), bytes")
    print(f"{'n':>3s} {'state':>7s} {'-Os':>7s} {'-O2':>7s}")
    for n, (c, _py, _dq, sizes, *_f) in rows.items():
        print(f"{n:3d} {c['random']['state_bytes']:7d} {sizes['-Os']:7d} {sizes['-O2']:7d}")


if __name__ == "__main__":
    main()

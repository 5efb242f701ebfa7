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
code and the ``static const`` layout data, the start-basis tables among it).

Targets: paper16 trajectory <= 1 us a call, random <= 2 us; 64 thrusters <= 4x paper16.

Run: ``python benchmarks/bench_flight.py [--calls 1000000] [--quick] [--write-docs]``.
``--write-docs`` writes the run's tables into ``docs/guide/flight.md`` (between the
marks of its "Footprint and speed" section).
"""

from __future__ import annotations

import argparse
import json
import os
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
from thrustalloc.flight.render import int_kind, render
from thrustalloc.spanning import positive_span_lp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pages import markdown_table, write_between
from bench_allocators import median_us, random_stream, raw_daqp, trajectory_stream

PAGE = Path(__file__).resolve().parents[1] / "docs" / "guide" / "flight.md"
MARK_BEGIN = "<!-- speed tables: benchmarks/bench_flight.py --write-docs -->"
MARK_END = "<!-- end of the speed tables -->"
SPEED = (
    ("n", "thrusters"),
    ("state", "`sizeof(NAME_state)`, B"),
    ("os", "object `-Os`, B"),
    ("o2", "object `-O2`, B"),
    ("tables", "start tables, B"),
    ("trajectory", "trajectory, µs a call"),
    ("random", "random, µs a call"),
    ("pivots", "random, pivots a call"),
    ("lp", "the library's `allocate()`, random, µs"),
)
WORST = (
    ("n", "thrusters"),
    ("max_pivots", "most pivots in a call"),
    ("bound", "bound"),
    ("worst_us", "slowest call, re-timed, µs"),
    ("failed_finite", "failed on a finite demand"),
    ("bad", "bad answers"),
    ("san_reports", "sanitizer reports"),
    ("san_bad", "bad answers, sanitized"),
)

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


def table_bytes(data) -> int:
    """Bytes of the start-basis tables in the C data (B^-1 doubles and their int lists)."""
    size = {"unsigned char": 1, "short": 2, "int": 4}
    floats = sum(8 * len(v) for k, v in data.arrays.items() if k.startswith("SB"))
    return floats + sum(size[int_kind(v)] * max(1, len(v)) for v in data.tables.values())


def build(config: ta.ThrusterConfig, folder: Path) -> tuple[Path, dict[str, int]]:
    """The timing program of ``config`` and the object sizes (and the tables' bytes)."""
    data = flight_data(config)
    header, source = render(data, "bench")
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
        text, rw, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
        sizes[opt] = text + rw + bss
    sizes["tables"] = table_bytes(data)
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
    p.add_argument("--write-docs", action="store_true", help="the tables into flight.md")
    args = p.parse_args()
    load_before = os.getloadavg()[0]
    if args.quick:
        args.calls, args.fuzz_calls, args.sanitized_calls = 100_000, 100_000, 20_000
    cc = require_compiler()
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    compiler = version.splitlines()[0]
    print(f"C compiler: {cc} ({compiler}); {args.calls} calls per stream")
    print(f"load average {load_before:.2f} on {os.cpu_count()} cores")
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
    print(
        "\nfootprint: sizeof(prefix_state), object size (text + data + bss) and the start "
        "tables' share of it (their static const data), bytes"
    )
    print(f"{'n':>3s} {'state':>7s} {'-Os':>7s} {'-O2':>7s} {'tables':>7s}")
    for n, (c, _py, _dq, sizes, *_f) in rows.items():
        print(
            f"{n:3d} {c['random']['state_bytes']:7d} {sizes['-Os']:7d} {sizes['-O2']:7d} "
            f"{sizes['tables']:7d}"
        )
    load_after = os.getloadavg()[0]
    print(f"load average after: {load_after:.2f}")
    if args.write_docs:
        conditions = {
            "calls": args.calls,
            "repeat": args.repeat,
            "fuzz": args.fuzz_calls,
            "sanitized": args.sanitized_calls,
            "compiler": compiler,
            "cores": os.cpu_count(),
            "load": (load_before, load_after),
        }
        write_between(PAGE, MARK_BEGIN, MARK_END, page_text(rows, conditions))
        print(f"wrote the tables into {PAGE}")


def _cell(key: str, value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3f}" if value < 10 else f"{value:.1f}"
    return f"{value:,}" if isinstance(value, int) else str(value)


def page_text(rows: dict, cond: dict) -> str:
    """What flight.md shows of a run: its conditions, the speed and worst-case tables."""
    speed, worst = [], []
    for n, (c, py, _dq, sizes, fuzz, san) in rows.items():
        speed.append(
            {
                "n": "16 (paper16)" if n == 16 else str(n),
                "state": c["random"]["state_bytes"],
                "os": sizes["-Os"],
                "o2": sizes["-O2"],
                "tables": sizes["tables"],
                "trajectory": c["trajectory"]["cpu_ns"] / 1e3,
                "random": c["random"]["cpu_ns"] / 1e3,
                "pivots": c["random"]["pivots"],
                "lp": py["random"],
            }
        )
        f, s = fuzz.counts, san.counts
        reports = san.stderr.count("runtime error") + san.stderr.count("ERROR: AddressSanitizer")
        worst.append(
            {
                "n": str(n),
                "max_pivots": int(f["max_iterations"]),
                "bound": int(f["bound"]),
                "worst_us": f["worst_ns"] / 1e3,
                "failed_finite": int(f["failed_finite"]),
                "bad": int(f["bad"]),
                "san_reports": reports,
                "san_bad": int(s.get("bad", -1)),
            }
        )
    p16, p64 = rows[16][0], rows[max(rows)][0]
    ratio = {s: p64[s]["cpu_ns"] / p16[s]["cpu_ns"] for s in ("trajectory", "random")}
    head = (
        f"{cond['calls']:,} calls a stream, best of {cond['repeat']} passes in process CPU "
        f"time; {cond['compiler']}, `-O2`; {cond['cores']} cores shared with other work, "
        f"load average {cond['load'][0]:.1f} before and {cond['load'][1]:.1f} after the run."
    )
    targets = (
        f"Against the targets: paper16 trajectory {speed[0]['trajectory']:.3f} µs (at most "
        f"1), random {speed[0]['random']:.2f} µs (at most 2); {max(rows)} thrusters "
        f"{ratio['trajectory']:.2f}x (trajectory) and {ratio['random']:.2f}x (random) "
        "paper16 (at most 4x)."
    )
    fuzzed = (
        f"Worst case over {cond['fuzz']:,} fuzzed calls (every kind of demand under random "
        f"limits), and the same fuzz under `-fsanitize=address,undefined` "
        f"({cond['sanitized']:,} calls a layout):"
    )
    return "\n\n".join(
        [
            head,
            markdown_table(SPEED, speed, _cell),
            targets,
            fuzzed,
            markdown_table(WORST, worst, _cell),
        ]
    )


if __name__ == "__main__":
    main()

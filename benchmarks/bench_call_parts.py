"""What each piece of one ``lp`` ``allocate()`` and one ``set_limits`` costs, paper16.

The floor under the per-call targets of ``bench_allocators.py``: the whole call, then
each piece timed alone on the same inputs (median over the calls, best of
``--repeat`` runs, the timer's own cost taken off):

* ``allocate()`` on the trajectory stream: the wrench check (``wrench_and_size``), the
  compiled call as ``allocate()`` makes it (``Allocator._hot``: the simplex chain and
  its met test) and, of that, the kernel's own time (the same call in a compiled
  loop), the ``Allocation`` (``allocation_from``), the lock and one clock reading;
* ``set_limits(f_max=array)`` (a derate every call): parsing with the rule, the
  install (``_set_limit_arrays``) and, of that, the verdict's band, the fixed-thruster
  mask and the compiled push into the chain.

Run: ``python benchmarks/bench_call_parts.py [--calls 2000] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_allocators import raw_daqp, trajectory_stream

import thrustalloc as ta
from thrustalloc.allocation import Status, allocation_from
from thrustalloc.allocators.limits import parse_limits
from thrustalloc.wrench import wrench_and_size


def median_ns(fn: Callable[[object], object], data: Sequence[object], repeat: int) -> float:
    """Best (over ``repeat`` runs) median time of ``fn(x)`` over ``data``, nanoseconds."""
    best = np.inf
    for _ in range(repeat):
        t = np.empty(len(data))
        for i, x in enumerate(data):
            t0 = time.perf_counter_ns()
            fn(x)
            t[i] = time.perf_counter_ns() - t0
        best = min(best, float(np.median(t)))
    return best


def kernel_ns(lp: ta.Allocator, W: np.ndarray, repeat: int) -> float:
    """The compiled call's own time per demand: the same call in a compiled loop."""
    from numba import njit

    from thrustalloc.solvers import _simplex_kernel as kernel

    packed = kernel.chain_packed

    @njit(cache=False)
    def loop(FB, IB, W, out):  # pragma: no cover - compiled
        s = 0
        for k in range(W.shape[0]):
            s += packed(FB, IB, W[k], out)[0]
        return s

    chain = lp._chain0
    loop(chain._FB, chain._IB, W[:3], lp._out)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        loop(chain._FB, chain._IB, W, lp._out)
        best = min(best, (time.perf_counter_ns() - t0) / len(W))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    cfg = ta.load_config("paper16")
    lp = ta.allocator("lp", cfg)
    W = trajectory_stream(cfg, args.calls)
    locked = [wrench_and_size(w)[0] for w in W]
    r = args.repeat
    empty = median_ns(lambda _: None, W, r)
    hot, out, lock = lp._hot, lp._out, lp._lock
    opts = lp.options
    rows = {
        "raw daqp update+solve (trajectory)": median_ns(raw_daqp(cfg), W, r),
        "lp allocate() (trajectory)": median_ns(lp.allocate, W, r),
        "  wrench_and_size": median_ns(wrench_and_size, W, r),
        "  the compiled call (Allocator._hot)": median_ns(lambda w: hot(w, out), locked, r),
        "    of it, the kernel's own time": kernel_ns(lp, W, r) + empty,
        "  allocation_from": median_ns(
            lambda w: allocation_from(
                out.tobytes(),
                w,
                Status.OPTIMAL,
                "lp",
                cfg,
                opts,
                "simplex",
                0.0,
                1,
                "",
                "",
                0.0,
                0.0,
            ),
            locked,
            r,
        ),
        "  the lock, taken and released": median_ns(
            lambda _: (lock.acquire(), lock.release()), W, r
        ),
        "  one clock reading": median_ns(lambda _: time.perf_counter(), W, r),
    }
    rng = np.random.default_rng(4)
    highs = [np.asarray(cfg.f_max) * rng.uniform(0.7, 1.0, cfg.n) for _ in range(args.calls)]
    lp.set_limits(f_max=highs[0])
    tables, current, verdict = lp._limit_tables, lp.limits, lp._verdict
    bytes_views = [np.frombuffer(h.tobytes()) for h in highs]
    push = lp._bounds_call
    rows.update(
        {
            "lp set_limits(f_max=array)": median_ns(lambda h: lp.set_limits(None, h), highs, r),
            "  parse_limits (with the rule)": median_ns(
                lambda h: parse_limits(cfg, None, h, *current, lookup=tables[0], rated=tables[1]),
                highs,
                r,
            ),
            "  install (_set_limit_arrays)": median_ns(
                lambda h: lp._set_limit_arrays(current.f_min, h), bytes_views, r
            ),
            "    the verdict's band (with_limits)": median_ns(
                lambda h: verdict.with_limits(current.f_min, h), bytes_views, r
            ),
            "    the fixed-thruster mask": median_ns(
                lambda h: b"\x01" in (current.f_min == h).tobytes(), bytes_views, r
            ),
            "    the compiled push (bounds_call)": median_ns(
                lambda h: push(verdict.f_min, verdict.f_max, verdict.lo, verdict.hi),
                bytes_views,
                r,
            ),
        }
    )
    print(f"paper16, median of {args.calls} calls, best of {r} runs, microseconds")
    for label, ns in rows.items():
        print(f"{label:40s} {(ns - empty) / 1000:6.2f}")


if __name__ == "__main__":
    main()

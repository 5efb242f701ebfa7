"""Cost of changing the thrust limits between calls, on paper16.

For each allocator (and lp/qp backend) it times, interleaved in one run so the
machine's load hits both alike:

* ``allocate``: one ``allocate()`` on a trajectory of attainable demands (a slow
  random walk in thrust space, as a control loop sees them), limits unchanged;
* ``set+allocate``: ``set_limits(...)`` followed by the next ``allocate()``, with the
  limits changing every call. Three kinds of change:

  - ``failure``: one thruster switched off (``f_min = f_max = 0``) and back on,
    alternately, a different thruster every time;
  - ``derate``: every ``f_max`` scaled by a random factor in [0.7, 1];
  - ``rate``: the ``max_rate``/``dt`` option (a new window every call, no
    ``set_limits`` call of the user's), timed as ``allocate()`` of an allocator built
    with ``max_rate = 0.02 N/s``, ``dt = 0.1 s`` (2 mN per step);

* ``rebuild``: building a new allocator for a layout with the new limits, which is
  what limits cost before ``set_limits``.

``set`` is ``set_limits`` alone (of the ``failure`` change). The ratio column is
``set+allocate / allocate`` (median over the calls, best of
``--repeat`` runs). Target (issue 9): at most 2 on paper16.

Run: ``python benchmarks/bench_limits.py [--calls 2000] [--repeat 3] [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import thrustalloc as ta

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_allocators import trajectory_stream

CASES = [
    ("lp", "simplex"),
    ("lp", "highs"),
    ("qp", "daqp"),
    ("pinv", None),
    ("nullspace", None),
]


def limit_changes(config: ta.ThrusterConfig, kind: str, calls: int, seed: int = 2) -> list:
    """``(f_min, f_max)`` arguments of set_limits for each call."""
    rng = np.random.default_rng(seed)
    n = config.n
    out = []
    for k in range(calls):
        if kind == "failure":
            name = config.names[(k // 2) % n]
            value = 0.0 if k % 2 == 0 else float(config.f_max[(k // 2) % n])
            lo = {name: 0.0 if k % 2 == 0 else float(config.f_min[(k // 2) % n])}
            out.append((lo, {name: value}))
        else:
            out.append((None, config.f_max * rng.uniform(0.7, 1.0, n)))
    return out


def build(name: str, backend: str | None, config: ta.ThrusterConfig, **opts) -> ta.Allocator:
    if backend is not None:
        opts["backend"] = backend
    return ta.allocator(name, config, **opts)


def timings(
    name: str, backend: str | None, config: ta.ThrusterConfig, calls: int, repeat: int
) -> dict[str, float]:
    """Median microseconds of each measurement (best of ``repeat`` runs)."""
    demands = trajectory_stream(config, calls)
    plain = build(name, backend, config)
    changed = build(name, backend, config)
    rated = build(name, backend, config, max_rate=0.02, dt=0.1) if name in ("lp", "qp") else None
    changes = {k: limit_changes(config, k, calls) for k in ("failure", "derate")}
    best: dict[str, float] = {}
    for _ in range(repeat):
        t = {k: np.empty(calls) for k in ("allocate", "failure", "derate", "rate", "set")}
        for alloc in filter(None, (plain, changed, rated)):  # warm up
            for w in demands[:20]:
                alloc.allocate(w)
        for i, w in enumerate(demands):
            t0 = time.perf_counter()
            plain.allocate(w)
            t1 = time.perf_counter()
            t["allocate"][i] = t1 - t0
            for kind in ("failure", "derate"):
                lo, hi = changes[kind][i]
                t0 = time.perf_counter()
                changed.set_limits(lo, hi)
                t1 = time.perf_counter()
                changed.allocate(w)
                t[kind][i] = time.perf_counter() - t0
                if kind == "failure":
                    t["set"][i] = t1 - t0
            changed.reset_limits()
            if rated is not None:
                t0 = time.perf_counter()
                rated.allocate(w)
                t["rate"][i] = time.perf_counter() - t0
        for k, v in t.items():
            if k == "rate" and rated is None:
                continue
            best[k] = min(best.get(k, np.inf), float(np.median(v)) * 1e6)
    # rebuild: a new allocator for a layout with the derated limits
    f_max = config.f_max * 0.9
    cfg = ta.ThrusterConfig(
        names=config.names,
        positions=config.positions,
        directions=config.directions,
        f_max=f_max,
        f_min=config.f_min,
        com=config.com,
    )
    t0 = time.perf_counter()
    build(name, backend, cfg)
    best["rebuild"] = (time.perf_counter() - t0) * 1e6
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="300 calls, 1 run")
    args = parser.parse_args(argv)
    calls, repeat = (300, 1) if args.quick else (args.calls, args.repeat)
    config = ta.load_config("paper16")
    print(
        f"paper16: {config.n} thrusters; median microseconds per call over {calls} calls "
        f"(best of {repeat}); ratio = set+allocate / allocate"
    )
    head = (
        f"{'allocator':10} {'backend':9} {'allocate':>9} {'set':>7} {'failure':>9} {'x':>5} "
        f"{'derate':>9} {'x':>5} {'rate':>9} {'x':>5} {'rebuild':>10}"
    )
    print(head)
    for name, backend in CASES:
        t = timings(name, backend, config, calls, repeat)
        base = t["allocate"]
        rate = f"{t['rate']:9.1f} {t['rate'] / base:5.2f}" if "rate" in t else f"{'-':>9} {'-':>5}"
        print(
            f"{name:10} {backend or '-':9} {base:9.1f} {t['set']:7.1f} {t['failure']:9.1f} "
            f"{t['failure'] / base:5.2f} {t['derate']:9.1f} {t['derate'] / base:5.2f} "
            f"{rate} {t['rebuild']:10.0f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

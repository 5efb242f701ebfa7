"""Microseconds per ``allocate()`` of the default ``lp`` and ``qp`` on paper16 (check costs).

The two demand streams of ``bench_allocators.py`` (random, 20 % out of reach; a slow
control-loop trajectory), default backends only, with raw ``daqp.Model`` update+solve
of the qp problem on the same demands as the yardstick, so that two trees can be
compared in one sitting: run it with each tree's interpreter, one after the other.
Targets: lp trajectory <= 0.5x and random <= 1.0x raw daqp, qp <= 1.3x.

Run: ``python benchmarks/bench_hotpath.py [--calls 2000] [--repeat 5] [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_allocators import median_us, random_stream, raw_daqp, trajectory_stream

import thrustalloc as ta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="500 calls, 2 repeats")
    args = parser.parse_args()
    calls, repeat = (500, 2) if args.quick else (args.calls, args.repeat)
    config = ta.load_config("paper16")
    streams = {
        "random": random_stream(config, calls),
        "trajectory": trajectory_stream(config, calls),
    }
    print(f"thrustalloc from {Path(ta.__file__).parent}")
    print(f"best median of {repeat} runs of {calls} calls, microseconds per allocate()")
    daqp = raw_daqp(config)
    ref = {s: median_us(daqp, w, repeat) for s, w in streams.items()}
    print(
        f"raw daqp.Model update+solve of the qp problem: random {ref['random']:6.1f}   "
        f"trajectory {ref['trajectory']:6.1f}"
    )
    for name in ("lp", "qp"):
        alloc = ta.allocator(name, config)
        t = {s: median_us(alloc.allocate, w, repeat) for s, w in streams.items()}
        print(
            f"{name}  {alloc.backend:10s} random {t['random']:6.1f} "
            f"({t['random'] / ref['random']:.2f}x daqp)   trajectory {t['trajectory']:6.1f} "
            f"({t['trajectory'] / ref['trajectory']:.2f}x daqp)"
        )


if __name__ == "__main__":
    main()

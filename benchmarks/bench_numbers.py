"""Cost of the one conversion of numbers on the per-cycle calls, on paper16.

Times, best of ``--repeat`` runs of ``--calls`` calls each, in microseconds per call:

* ``real_array``: the conversion alone on a float64 array of 16 thrusts;
* ``set_limits(array)`` and ``set_limits(mapping)``: new ``f_max`` for all thrusters
  as an array, and for one thruster by name (lp);
* ``on_times``: one ``PulseModulator.on_times`` call (remainder mode);
* ``allocate``: one lp ``allocate()``, for scale (its wrench check is its own).

Run: ``python benchmarks/bench_numbers.py [--calls 2000] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np

import thrustalloc as ta
from thrustalloc.numeric import real_array


def main() -> None:
    """Print one line per timed call."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    config = ta.load_config("paper16")
    lp = ta.allocator("lp", config)
    f_max = np.full(config.n, 0.03)
    thrusts = np.full(config.n, 0.01)
    pm = ta.PulseModulator(config.f_max, 0.1, min_on_time=0.02, mode="remainder")
    wrench = [0.0, 0.0, 0.0, 0.01, 0.0, 0.0]
    cases = {
        "real_array": lambda: real_array(thrusts, "thrusts"),
        "set_limits(array)": lambda: lp.set_limits(f_max=f_max),
        "set_limits(mapping)": lambda: lp.set_limits(f_max={"T1": 0.03}),
        "on_times": lambda: pm.on_times(thrusts),
        "allocate": lambda: lp.allocate(wrench),
    }
    for name, call in cases.items():
        best = min(timeit.repeat(call, number=args.calls, repeat=args.repeat))
        print(f"{name:20s} {best / args.calls * 1e6:8.2f} us")


if __name__ == "__main__":
    main()

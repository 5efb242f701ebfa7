"""Closed-loop harness timing: the default 600 s manoeuvre per allocator.

Targets: 600 s at 10 Hz with 1 ms dynamics in under 10 s per allocator, in free space
and with the full plant of ``benchmarks/scenarios/full_plant.toml`` (Hill-frame CW
translation, gravity gradient, execution errors on every firing, sensor noise, PID);
pulsed lp with a 20 ms minimum on-time settles to within 0.5° (the table at the end
gives, per pulse mode, what it reaches).

Reports, per allocator, the wall time of the whole run, the part spent in
allocate() and the rest (controller, plant, integration, recording), and the
kernel's compile time: cold (an empty numba cache, in a fresh process) and warm
(loaded from the on-disk cache, in a fresh process).

    python benchmarks/bench_sim.py [--allocators lp,qp] [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FULL_PLANT = Path(__file__).resolve().parent / "scenarios" / "full_plant.toml"

_COMPILE = (
    "import time, thrustalloc as ta\n"
    "from thrustalloc.sim import default_scenario, run\n"
    "sc = default_scenario(duration=0.1)\n"
    "r = run(sc, ta.allocator('pinv', sc.layout))\n"
    "print(r.compile_time_s)\n"
)


def compile_times() -> tuple[float, float]:
    """Cold and warm kernel compile/load times, each in a fresh process."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            p = subprocess.run(
                [sys.executable, "-c", _COMPILE], env=env, capture_output=True, text=True
            )
            p.check_returncode()
            out.append(float(p.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def best_run(sc, name: str, repeat: int):
    """The fastest of ``repeat`` runs of ``sc`` with a fresh allocator ``name``."""
    import thrustalloc as ta
    from thrustalloc.sim import run

    best = None
    for _ in range(repeat):
        alloc = ta.allocator(name, sc.layout)
        t0 = time.perf_counter()
        r = run(sc, alloc)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, r)
    return best


def timing_table(sc, names: list[str], repeat: int, errors: bool = False) -> None:
    """Per allocator: wall time of the run, allocate() part, the rest (and the errors)."""
    extra = f" {'fuel N·s':>8} {'final °':>8} {'final m':>8}" if errors else ""
    print(f"{'allocator':10} {'run s':>7} {'allocate s':>11} {'rest s':>7} {'alloc µs':>9}{extra}")
    for name in names:
        wall, r = best_run(sc, name, repeat)
        alloc_s = r.allocate_time_us_median * 1e-6 * sc.steps
        more = (
            f" {r.fuel_Ns:8.3f} {r.final_attitude_error_deg:8.3g} {r.final_position_error_m:8.3g}"
            if errors
            else ""
        )
        print(f"{name:10} {wall:7.2f} {alloc_s:11.2f} {wall - alloc_s:7.2f} "
              f"{r.allocate_time_us_median:9.1f}{more}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--allocators", default="lp,qp,pinv,nullspace")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one repeat, no compile timing")
    args = ap.parse_args()
    import thrustalloc as ta
    from thrustalloc.sim import default_scenario, load_scenario, run
    from thrustalloc.sim.assembly import describe_models

    if not args.quick:
        cold, warm = compile_times()
        print(f"kernel compile, empty cache: {cold:.2f} s; loaded from cache: {warm:.2f} s")
    sc = default_scenario()
    run(default_scenario(duration=0.1), ta.allocator("pinv", sc.layout))  # load the kernel
    repeat = 1 if args.quick else args.repeat
    print(f"{sc.name}: {sc.duration:g} s, {sc.steps} control steps, "
          f"dynamics step {sc.dynamics_step * 1e3:g} ms; best of {repeat}")  # fmt: skip
    names = args.allocators.split(",")
    timing_table(sc, names, repeat)
    print("allocate s = median allocate() time x steps; rest = controller, plant, RK4, record")
    print()
    full = load_scenario(FULL_PLANT)
    run(full.replace(duration=0.1), ta.allocator("pinv", full.layout))  # the plant's kernel
    print(f"{full.name} ({FULL_PLANT.name}): {full.duration:g} s, dynamics step "
          f"{full.dynamics_step * 1e3:g} ms; best of {repeat}")  # fmt: skip
    for line in describe_models(full):
        print(f"  {line}")
    timing_table(full, names, repeat, errors=True)
    print("final °, final m = attitude and position errors at the end")
    print()
    print("lp, pulsed, 20 ms minimum on-time (settled: within 0.5° and 0.05 m to the end)")
    print(f"{'pulses':28} {'fuel N·s':>8} {'settled s':>9} {'final °':>9} {'max after °':>11}")
    for label, pulses in [
        ("continuous", None),
        ("plain, no minimum on-time", {"mode": "plain"}),
        ("plain 20 ms", {"mode": "plain", "min_on_time": 0.02}),
        ("schmitt 20 ms", {"mode": "schmitt", "min_on_time": 0.02}),
        ("remainder 20 ms", {"mode": "remainder", "min_on_time": 0.02}),
    ]:
        r = run(sc.replace(pulses=pulses), ta.allocator("lp", sc.layout))
        settled = "never" if r.settling_time_s is None else f"{r.settling_time_s:.1f}"
        print(f"{label:28} {r.fuel_Ns:8.3f} {settled:>9} {r.final_attitude_error_deg:9.3g} "
              f"{r.max_attitude_error_deg:11.3g}")  # fmt: skip
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"load average: {load} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()

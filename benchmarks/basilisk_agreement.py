"""Fly the default manoeuvre in the harness and in Basilisk and compare the results.

For each allocator and pulse mode, runs ``thrustalloc.sim.run`` (exact pulse edges) and
``thrustalloc.basilisk.run_scenario`` (Basilisk's spacecraft hub and thrusters, which
switch where their RK4 stages fall) on the same scenario and prints final attitude and
position error, fuel and settling time of both, and the largest difference of the error
histories, and the largest attitude error over the last 60 s (pulsed runs end in a small
limit cycle, so the error at one instant depends on its phase). Basilisk needs about a
minute per 600 s run at a 1 ms step (16 thrusters), the harness a few seconds.

    python benchmarks/basilisk_agreement.py                  # 600 s, lp and qp, 3 modes
    python benchmarks/basilisk_agreement.py --quick          # 60 s, lp, plain pulses
    python benchmarks/basilisk_agreement.py --steps 0.001 0.00025   # step convergence
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from thrustalloc import allocator
from thrustalloc.basilisk import run_scenario
from thrustalloc.sim import default_scenario, run

MODES = {
    "plain": {"mode": "plain"},
    "schmitt20ms": {"mode": "schmitt", "min_on_time": 0.02},
    "remainder20ms": {"mode": "remainder", "min_on_time": 0.02},
}


def compare(name: str, pulses: dict, duration: float, step: float) -> dict:
    sc = default_scenario(duration=duration, pulses=pulses, dynamics_step=step)
    t0 = time.perf_counter()
    h = run(sc, allocator(name, sc.layout))
    t1 = time.perf_counter()
    b = run_scenario(sc, name)
    t2 = time.perf_counter()
    tail = h.record.time >= duration - min(60.0, duration / 10)  # the last 60 s
    d_att = np.abs(h.record.attitude_error_deg - b.attitude_error_deg)
    d_pos = np.abs(h.record.position_error_m - b.position_error_m)
    return {
        "allocator": name,
        "pulses": pulses,
        "duration_s": duration,
        "dynamics_step_s": step,
        "harness": {
            "final_attitude_error_deg": h.final_attitude_error_deg,
            "final_position_error_m": h.final_position_error_m,
            "fuel_Ns": h.fuel_Ns,
            "settling_time_s": h.settling_time_s,
            "tail_max_attitude_error_deg": float(h.record.attitude_error_deg[tail].max()),
            "run_time_s": t1 - t0,
        },
        "basilisk": {
            "final_attitude_error_deg": b.final_attitude_error_deg,
            "final_position_error_m": b.final_position_error_m,
            "fuel_Ns": b.fuel_Ns,
            "settling_time_s": b.settling_time_s,
            "tail_max_attitude_error_deg": float(b.attitude_error_deg[tail].max()),
            "run_time_s": t2 - t1,
        },
        "max_diff_attitude_error_deg": float(d_att.max()),
        "max_diff_position_error_m": float(d_pos.max()),
        "fuel_rel_diff": abs(h.fuel_Ns - b.fuel_Ns) / h.fuel_Ns,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="60 s, lp, plain pulses")
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--allocators", nargs="+", default=["lp", "qp"])
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    p.add_argument("--steps", nargs="+", type=float, default=[0.001], help="dynamics steps, s")
    p.add_argument("--json", help="also write the results to this file")
    args = p.parse_args()
    if args.quick:
        args.duration, args.allocators, args.modes = 60.0, ["lp"], ["plain"]
    rows = []
    for step in args.steps:
        for mode in args.modes:
            for name in args.allocators:
                r = compare(name, MODES[mode], args.duration, step)
                rows.append(r)
                h, b = r["harness"], r["basilisk"]
                print(
                    f"{name:5s} {mode:13s} h={step * 1e3:g}ms | final att "
                    f"{h['final_attitude_error_deg']:.4f} / "
                    f"{b['final_attitude_error_deg']:.4f} deg | last 60 s max "
                    f"{h['tail_max_attitude_error_deg']:.4f} / "
                    f"{b['tail_max_attitude_error_deg']:.4f} deg"
                    f" | pos {h['final_position_error_m'] * 1e3:.3f} / "
                    f"{b['final_position_error_m'] * 1e3:.3f} mm | fuel {h['fuel_Ns']:.4f} / "
                    f"{b['fuel_Ns']:.4f} N·s ({r['fuel_rel_diff']:.2%}) | settle "
                    f"{h['settling_time_s']} / {b['settling_time_s']} s | max diff att "
                    f"{r['max_diff_attitude_error_deg']:.4f} deg pos "
                    f"{r['max_diff_position_error_m'] * 1e3:.3f} mm | run "
                    f"{h['run_time_s']:.1f} / {b['run_time_s']:.1f} s",
                    flush=True,
                )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()

"""Soak: a million calls of one long-lived lp and qp allocator across the boundary.

The demand follows a trajectory that leaves and re-enters the attainable set again
and again: a random walk of thrusts ``F_k`` inside the box (clipped at the limits),
mapped to the wrench ``D F_k`` and stretched away from the centre of the attainable set
by a factor that swings between 0.6 and 3.0 every ``--period`` calls. Counted:

* ``failed``: answers that are not an executable answer (``failed`` or
  ``out_of_limits``), non-finite or outside the limits, or calls that raise;
* ``differ``: every ``--compare-every``-th call is repeated on a freshly built
  allocator of the same options; the answers must agree (same status; lp fuel to
  1e-9 relative, with a floor of 1e-12 of the total rated thrust; qp thrusts to 1e-6
  f_max).

Both must be 0. Also printed: statuses, how often the trajectory crossed the
boundary (changes between ``optimal`` and ``saturated``), and call times.

Run: ``python benchmarks/soak.py [--calls 1000000] [--allocators lp,qp]
[--layout paper16] [--backend NAME] [--setting time_limit=0.2]``.
Exit code 1 when any count is not 0.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from typing import Any

import numpy as np
from stress import layouts, same_answer, within

import thrustalloc as ta


def trajectory(cfg: ta.ThrusterConfig, calls: int, period: int, seed: int) -> np.ndarray:
    """Demands crossing the attainable boundary about twice per ``period`` calls."""
    rng = np.random.default_rng(seed)
    lo, hi = cfg.f_min, cfg.f_max
    mid = 0.5 * (lo + hi)
    centre = cfg.D @ mid
    f = rng.uniform(lo, hi)
    out = np.empty((calls, 6))
    k = np.arange(calls)
    stretch = 1.8 + 1.2 * np.sin(2 * np.pi * k / period)
    steps = rng.normal(0, 0.02, size=(calls, cfg.n)) * (hi - lo)
    for i in range(calls):
        f = np.clip(f + steps[i], lo, hi)
        out[i] = centre + stretch[i] * (cfg.D @ f - centre)
    return out


def parse_settings(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key] = float(value) if any(c in value for c in ".e") else int(value)
        except ValueError:
            out[key] = value
    return out


def soak(
    name: str, cfg: ta.ThrusterConfig, demands: np.ndarray, every: int, **options: Any
) -> bool:
    alloc = ta.allocator(name, cfg, **options)
    statuses: dict[str, int] = {}
    failed = differ = compared = crossings = 0
    last = None
    slowest = 0.0
    examples: list[str] = []
    t0 = time.perf_counter()
    chunk = max(1, len(demands) // 10)
    for i, w in enumerate(demands):
        try:
            a = alloc.allocate(w)
        except Exception as exc:
            failed += 1
            if len(examples) < 5:
                examples.append(f"call {i}: {type(exc).__name__}: {exc}")
            continue
        slowest = max(slowest, a.solve_time)
        s = a.status
        statuses[s.value] = statuses.get(s.value, 0) + 1
        if s not in (ta.Status.OPTIMAL, ta.Status.SATURATED) or not (
            np.all(np.isfinite(a.thrusts)) and within(cfg, a.thrusts)
        ):
            failed += 1
            if len(examples) < 5:
                examples.append(f"call {i}: {s} {a.message[:160]}")
        if (
            last is not None
            and s is not last
            and {s, last}
            == {
                ta.Status.OPTIMAL,
                ta.Status.SATURATED,
            }
        ):
            crossings += 1
        last = s
        if i % every == every - 1:
            fresh = ta.allocator(name, cfg, **alloc.options).allocate(w)
            compared += 1
            if not same_answer(alloc, a, fresh):
                differ += 1
                if len(examples) < 10:
                    examples.append(
                        f"call {i}: {s} fuel {a.fuel:.12g} vs fresh {fresh.status} "
                        f"fuel {fresh.fuel:.12g}"
                    )
        if (i + 1) % chunk == 0:
            print(
                f"  {name}: {i + 1} calls, {time.perf_counter() - t0:.0f} s, "
                f"failed {failed}, differ {differ}",
                flush=True,
            )
    elapsed = time.perf_counter() - t0
    print(f"{name} ({alloc.backend}, options {dict(alloc.options)}):")
    print(f"  calls {len(demands)}, {elapsed:.0f} s, {elapsed / len(demands) * 1e6:.1f} us/call")
    print(f"  statuses: {statuses}; boundary crossings: {crossings}")
    print(f"  slowest call: {slowest * 1e3:.2f} ms")
    print(f"  failed answers: {failed}")
    print(f"  differ from a fresh allocator: {differ} of {compared} compared")
    for e in examples:
        print(f"    e.g. {e}")
    return failed == 0 and differ == 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--calls", type=int, default=1_000_000, help="calls per allocator")
    p.add_argument("--allocators", default="lp,qp")
    p.add_argument("--layout", default="paper16", help="one of: " + ", ".join(layouts()))
    p.add_argument("--backend", default=None)
    p.add_argument("--setting", action="append", default=[], help="solver setting k=v")
    p.add_argument("--period", type=int, default=997)
    p.add_argument("--compare-every", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")  # pinv subset warnings; soak counts answers only
    cfg = layouts()[args.layout]
    demands = trajectory(cfg, args.calls, args.period, args.seed)
    print(
        f"soak: {args.calls} calls per allocator on {args.layout}, stretch 0.6..3.0 "
        f"every {args.period} calls, fresh-allocator check every {args.compare_every}th"
    )
    ok = True
    for name in args.allocators.split(","):
        options: dict[str, Any] = {}
        if args.backend:
            options["backend"] = args.backend
        if args.setting:
            options["solver_settings"] = parse_settings(args.setting)
        ok &= soak(name, cfg, demands, args.compare_every, **options)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

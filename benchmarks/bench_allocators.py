"""Hot-path microseconds per ``allocate()`` call of lp and qp on paper16, per backend.

Two demand streams:

* ``random``: independent random demands, 80 % attainable (``D F`` for ``F`` uniform in
  ``[0, 0.6 f_max]``) and 20 % out of reach (the same, times 6): the worst case for
  warm starts;
* ``trajectory``: a slow random walk of attainable demands, as a control loop sees them
  cycle after cycle.

Also times the same fuel-minimum LP written directly in cvxpy with Parameters (built
once, DPP, re-solved per demand), the way one would prototype it, and prints ratios.
Each timing is the best median of ``--repeat`` runs (the machine's noise only ever adds
time).

Run: ``python benchmarks/bench_allocators.py [--calls 2000] [--slow-calls 100]``.
Targets: the default backend of each allocator at <= 15 us median per call and
>= 50x faster than the cvxpy path.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import numpy as np

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class


def random_stream(config: ta.ThrusterConfig, calls: int, seed: int = 0) -> np.ndarray:
    """Independent demands, 80 % attainable and 20 % out of reach."""
    rng = np.random.default_rng(seed)
    w = (config.D @ (rng.uniform(0, 0.6, (config.n, calls)) * config.f_max[:, None])).T
    w[rng.random(calls) < 0.2] *= 6.0
    return w


def trajectory_stream(config: ta.ThrusterConfig, calls: int, seed: int = 1) -> np.ndarray:
    """A slow random walk in thrust space, mapped to (attainable) demands."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0, 0.3, config.n) * config.f_max
    out = np.empty((calls, 6))
    for k in range(calls):
        f = np.clip(f + rng.normal(0, 0.002, config.n) * config.f_max, 0, 0.6 * config.f_max)
        out[k] = config.D @ f
    return out


def median_us(fn: Callable[[np.ndarray], object], wrenches: np.ndarray, repeat: int) -> float:
    """Best (over ``repeat`` runs) median wall-clock time of one call, microseconds."""
    best = np.inf
    for _ in range(repeat):
        for w in wrenches[:20]:  # warm up
            fn(w)
        times = np.empty(len(wrenches))
        for i, w in enumerate(wrenches):
            t0 = time.perf_counter()
            fn(w)
            times[i] = time.perf_counter() - t0
        best = min(best, float(np.median(times)) * 1e6)
    return best


def cvxpy_lp(config: ta.ThrusterConfig, solver: str | None) -> Callable[[np.ndarray], None]:
    """The fuel-minimum LP in plain cvxpy, built once with a Parameter for the demand."""
    import cvxpy as cp

    F = cp.Variable(config.n)
    C = cp.Parameter(6)
    prob = cp.Problem(
        cp.Minimize(cp.sum(F)), [config.D @ F == C, F >= config.f_min, F <= config.f_max]
    )

    def solve(w: np.ndarray) -> None:
        C.value = w
        prob.solve(solver=solver)

    return solve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument(
        "--slow-calls",
        type=int,
        default=100,
        help="calls for the millisecond backends (cvxpy:*, qpsolvers:*)",
    )
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--config", default="paper16")
    args = parser.parse_args()
    config = ta.load_config(args.config)
    streams = {
        "random": random_stream(config, args.calls),
        "trajectory": trajectory_stream(config, args.calls),
    }
    rows: list[tuple[str, str, dict[str, float]]] = []
    base: dict[str, dict[str, float]] = {}
    for name in ("lp", "qp"):
        default = get_allocator_class(name).default_backend
        for backend in ta.available_backends(name):
            alloc = ta.allocator(name, config, backend=backend)
            slow = backend.startswith(("cvxpy", "qpsolvers"))
            times = {
                s: median_us(
                    alloc.allocate, w[: args.slow_calls] if slow else w, 1 if slow else args.repeat
                )
                for s, w in streams.items()
            }
            label = backend + (" (default)" if backend == default else "")
            if get_backend_approximate(backend, name):
                label += " [approximate]"
            rows.append((name, label, times))
            if backend == default:
                base[name] = times
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import cvxpy as cp

        for solver in (None, "CLARABEL", "HIGHS"):
            if solver is not None and solver not in cp.installed_solvers():
                continue
            fn = cvxpy_lp(config, solver)
            times = {s: median_us(fn, w[: args.slow_calls], 1) for s, w in streams.items()}
            rows.append(("lp", f"plain cvxpy + Parameters ({solver or 'its choice'})", times))
    cvx = {s: min(r[2][s] for r in rows if r[1].startswith("plain cvxpy")) for s in streams}
    print(
        f"{args.config}: {config.n} thrusters; microseconds per allocate() call, "
        f"best median of {args.repeat} runs of {args.calls} calls"
    )
    print(
        f"{'':5s}  {'backend':46s} {'random':>9s} {'x dflt':>7s} {'trajectory':>11s} "
        f"{'x dflt':>7s}"
    )
    for name, label, t in rows:
        b = base[name]
        print(
            f"{name:5s}  {label:46s} {t['random']:9.1f} {t['random'] / b['random']:7.1f} "
            f"{t['trajectory']:11.1f} {t['trajectory'] / b['trajectory']:7.1f}"
        )
    for name, t in base.items():
        print(
            f"{name} default: {t['random']:.1f} us (random), {t['trajectory']:.1f} us "
            f"(trajectory); the fastest plain-cvxpy LP is {cvx['random'] / t['random']:.0f}x "
            f"/ {cvx['trajectory'] / t['trajectory']:.0f}x slower"
        )


def get_backend_approximate(backend: str, kind: str) -> bool:
    from thrustalloc.solvers import get_backend

    return get_backend(backend).is_approximate(kind)


if __name__ == "__main__":
    main()

"""Hot-path microseconds per ``allocate()`` call of lp and qp on paper16, per backend.

Also times the same fuel-minimum LP written directly in cvxpy with Parameters (built
once, DPP, re-solved per demand), the way one would prototype it, and prints ratios.

Run: ``python benchmarks/bench_allocators.py [--calls 2000] [--cvxpy-calls 200]``.
Targets: the default backend of each allocator at <= 15 us median per call and
>= 50x faster than the cvxpy path.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class


def demand_stream(config: ta.ThrusterConfig, calls: int, seed: int = 0) -> np.ndarray:
    """Random demands, 80 % attainable (D F for F in the box) and 20 % out of reach."""
    rng = np.random.default_rng(seed)
    feasible = (config.D @ (rng.uniform(0, 0.6, (config.n, calls)) * config.f_max[:, None])).T
    out = rng.random(calls) < 0.2
    feasible[out] *= 6.0
    return feasible


def time_calls(fn, wrenches: np.ndarray, warmup: int = 50) -> list[float]:
    for w in wrenches[:warmup]:
        fn(w)
    times = []
    for w in wrenches:
        t0 = time.perf_counter()
        fn(w)
        times.append(time.perf_counter() - t0)
    return times


def cvxpy_lp(config: ta.ThrusterConfig, solver: str | None):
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


def summary(times: list[float]) -> tuple[float, float]:
    us = np.array(times) * 1e6
    return float(np.median(us)), float(np.percentile(us, 90))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--cvxpy-calls", type=int, default=200)
    parser.add_argument("--config", default="paper16")
    args = parser.parse_args()
    config = ta.load_config(args.config)
    wrenches = demand_stream(config, args.calls)
    rows = []
    for name in ("lp", "qp"):
        default = get_allocator_class(name).default_backend
        for backend in ta.available_backends(name):
            alloc = ta.allocator(name, config, backend=backend)
            calls = (
                wrenches
                if not backend.startswith(("cvxpy", "qpsolvers"))
                else wrenches[: args.cvxpy_calls]
            )
            med, p90 = summary(time_calls(alloc.allocate, calls))
            rows.append((name, backend + (" (default)" if backend == default else ""), med, p90))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import cvxpy as cp

        for solver in (None, "CLARABEL", "HIGHS"):
            if solver is not None and solver not in cp.installed_solvers():
                continue
            fn = cvxpy_lp(config, solver)
            med, p90 = summary(time_calls(fn, wrenches[: args.cvxpy_calls], warmup=5))
            rows.append(
                ("lp", f"plain cvxpy + Parameters ({solver or 'default solver'})", med, p90)
            )
    base = {r[0]: r[2] for r in rows if r[1].endswith("(default)")}
    cvx = min(r[2] for r in rows if r[1].startswith("plain cvxpy"))
    print(
        f"{args.config}: {config.n} thrusters, {args.calls} demands (20 % out of reach), "
        "microseconds per allocate() call"
    )
    print(f"{'alloc':5s}  {'backend':44s} {'median':>9s} {'p90':>9s} {'x default':>10s}")
    for name, backend, med, p90 in rows:
        print(f"{name:5s}  {backend:44s} {med:9.1f} {p90:9.1f} {med / base[name]:10.1f}")
    for name, med in base.items():
        print(
            f"{name} default: {med:.1f} us median; fastest plain-cvxpy LP path is "
            f"{cvx / med:.0f}x slower"
        )


if __name__ == "__main__":
    main()

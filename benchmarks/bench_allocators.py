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

Every row is also given as a ratio to raw ``daqp.Model`` update+solve of the ``qp``
problem on the same layout, measured in the same run (``x daqp``), so the numbers mean
the same on any machine. Further sections:

* per-call cost against layout size: random controllable layouts of 8 to 64 thrusters,
  trajectory and random demands, ``lp`` and ``qp`` defaults, and the ``lp`` build time;
  and ``qp`` on each exact backend, ``boxqp`` and ``daqp`` (``qpsizes``);
* saturated demands (all out of reach) against attainable ones;
* ``set_limits`` + ``allocate`` per call, when allocators have ``set_limits``;
* ``allocate_batch`` throughput (allocations per second) on paper16.

Run: ``python benchmarks/bench_allocators.py [--quick] [--calls 2000]``; ``--quick``
skips the millisecond backends (cvxpy:*, qpsolvers:*) and shortens the streams;
``--only batch --wrenches 100000`` runs the batch section alone at its full size.
Targets (issue "Speed that scales"): ``lp`` paper16 trajectory <= 0.5x and random
<= 1.0x raw daqp, saturated <= 3x the attainable cost; ``lp`` per call at 28 and 64
thrusters <= 2x and <= 4x its paper16 cost; ``lp`` build <= 0.5 s up to 64
thrusters; ``qp`` <= 1.3x raw daqp; ``allocate_batch`` on paper16 >= 1e6 lp/s
(attainable), >= 3e5/s (20 % out of reach), >= 2e5 qp/s, >= 5e6 pinv and nullspace/s.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import numpy as np

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class
from thrustalloc.solvers import get_backend
from thrustalloc.spanning import positive_span_lp

#: The issue's table, measured at 7f9eb66 on a quiet 2-core machine: the "before" column.
BEFORE = {
    "lp, trajectory / random stream": "1.29x / 1.71x raw daqp",
    "lp saturated vs attainable": "2.03x",
    "lp 28 / 64 thrusters vs paper16, build": "1.01x / 1.41x, 6 ms",
    "qp, trajectory / random stream": "3.88x raw daqp",
    "plain cvxpy vs lp": "91.7x",
    "batch lp trajectory / 20 % out of reach": "277k/s / 182k/s",
    "batch qp / nullspace": "110k/s / 3.34M/s",
    "set_limits + allocate vs allocate": "3.85x",
}
GOALS = {
    "lp, trajectory / random stream": "<= 0.5x / <= 1.0x",
    "lp saturated vs attainable": "<= 3x",
    "lp 28 / 64 thrusters vs paper16, build": "<= 2x / <= 4x, <= 0.5 s",
    "qp, trajectory / random stream": "<= 1.3x",
    "plain cvxpy vs lp": ">= 100x",
    "batch lp trajectory / 20 % out of reach": ">= 1M/s / >= 300k/s",
    "batch qp / nullspace": ">= 200k/s / >= 5M/s",
    "set_limits + allocate vs allocate": "<= 2x",
}
#: This run's figures for the summary, filled in by the sections that ran.
NOW: dict[str, str] = {}


def rate(x: float) -> str:
    """Allocations per second, short (``964k/s``, ``4.33M/s``)."""
    return f"{x / 1e6:.2f}M/s" if x >= 1e6 else f"{x / 1e3:.0f}k/s"


def summary_table() -> None:
    """The issue's table with this run's column: what, before, now, goal (Markdown)."""
    print("\n| what | before (7f9eb66) | now | goal |\n|---|---|---|---|")
    for what, before in BEFORE.items():
        print(f"| {what} | {before} | {NOW.get(what, 'not run')} | {GOALS[what]} |")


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


def raw_daqp(config: ta.ThrusterConfig) -> Callable[[np.ndarray], object]:
    """``daqp.Model`` update+solve of the ``qp`` allocator's problem, nothing around it.

    The model is set up directly with daqp from the allocator's matrices; each call
    computes the linear cost of the demand and calls ``update`` then ``solve``.
    """
    import daqp

    qp = ta.allocator("qp", config)
    n = config.n
    P, G, q0 = qp._P, qp._G, qp._q0
    lb, ub = config.f_min / config.f_max, np.ones(n)
    model = daqp.Model()
    flag, _ = model.setup(
        P, q0.copy(), np.zeros((0, n)), ub.copy(), lb.copy(), np.zeros(n, np.int32)
    )
    if flag < 0:
        raise RuntimeError(f"daqp setup failed ({flag})")

    def solve(w: np.ndarray) -> object:
        model.update(f=G @ w + q0)
        return model.solve()

    return solve


def saturated_stream(config: ta.ThrusterConfig, calls: int, seed: int = 2) -> np.ndarray:
    """A slow walk of demands all out of reach: largest component 3x the attainable one."""
    w = trajectory_stream(config, calls, seed)
    D = config.D
    reach = np.maximum(D * config.f_max, D * config.f_min).sum(axis=1).max()
    return w * (3.0 * reach / np.abs(w).max(axis=1, keepdims=True))


def controllable_layout(n: int, seed: int) -> ta.ThrusterConfig:
    """A random layout of ``n`` thrusters that positively spans the wrench space."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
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
    raise RuntimeError(f"no controllable random layout of {n} thrusters found")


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
        cp.Minimize(cp.sum(F)), [config.D @ F == C, config.f_min <= F, config.f_max >= F]
    )

    def solve(w: np.ndarray) -> None:
        C.value = w
        prob.solve(solver=solver)

    return solve


def backend_table(args: argparse.Namespace, config: ta.ThrusterConfig, ref: dict) -> None:
    """Every backend of lp and qp on one layout (the original table), with x daqp."""
    streams = {
        "random": random_stream(config, args.calls),
        "trajectory": trajectory_stream(config, args.calls),
    }
    rows: list[tuple[str, str, dict[str, float]]] = []
    for name in ("lp", "qp"):
        default = get_allocator_class(name).default_backend
        for backend in ta.available_backends(name):
            slow = backend.startswith(("cvxpy", "qpsolvers"))
            if slow and args.quick:
                continue
            alloc = ta.allocator(name, config, backend=backend)
            times = {
                s: median_us(
                    alloc.allocate, w[: args.slow_calls] if slow else w, 1 if slow else args.repeat
                )
                for s, w in streams.items()
            }
            label = backend + (" (default)" if backend == default else "")
            if get_backend(backend).is_approximate(name):
                label += " [approximate]"
            rows.append((name, label, times))
    cvx: dict[str, float] = {}
    if not args.quick:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import cvxpy as cp

            for solver in (None, "CLARABEL", "HIGHS"):
                if solver is not None and solver not in cp.installed_solvers():
                    continue
                fn = cvxpy_lp(config, solver)
                times = {s: median_us(fn, w[: args.slow_calls], 1) for s, w in streams.items()}
                rows.append(("lp", f"plain cvxpy + Parameters ({solver or 'its choice'})", times))
                for s in streams:
                    cvx[s] = min(cvx.get(s, np.inf), times[s])
    print(
        f"\n{args.config}: {config.n} thrusters; microseconds per allocate() call, best median "
        f"of {args.repeat} runs of {args.calls} calls; x daqp = ratio to raw daqp.Model "
        f"update+solve of the qp problem ({ref['random']:.1f} / {ref['trajectory']:.1f} us)"
    )
    print(
        f"{'':5s}  {'backend':46s} {'random':>9s} {'x daqp':>7s} {'trajectory':>11s} "
        f"{'x daqp':>7s}"
    )
    for name, label, t in rows:
        print(
            f"{name:5s}  {label:46s} {t['random']:9.1f} {t['random'] / ref['random']:7.2f} "
            f"{t['trajectory']:11.1f} {t['trajectory'] / ref['trajectory']:7.2f}"
        )
    qp = next(t for n, lab, t in rows if n == "qp" and "(default)" in lab)
    NOW["qp, trajectory / random stream"] = (
        f"{qp['trajectory'] / ref['trajectory']:.2f}x / "
        f"{qp['random'] / ref['random']:.2f}x raw daqp"
    )
    if cvx:
        lp = next(t for n, lab, t in rows if n == "lp" and "(default)" in lab)
        NOW["plain cvxpy vs lp"] = (
            f"{cvx['random'] / lp['random']:.0f}x (random) / "
            f"{cvx['trajectory'] / lp['trajectory']:.0f}x (trajectory)"
        )
        print(
            f"lp default vs the fastest plain-cvxpy LP: {cvx['random'] / lp['random']:.0f}x "
            f"(random) / {cvx['trajectory'] / lp['trajectory']:.0f}x (trajectory) faster"
        )


def size_table(args: argparse.Namespace, paper16_lp: dict) -> None:
    """Per-call cost against layout size, lp and qp defaults, ratio to raw daqp."""
    sizes = (8, 16, 28, 64) if args.quick else (8, 12, 16, 20, 28, 40, 48, 64)
    calls = max(200, args.calls // 2)
    print(
        f"\nper call against layout size (random controllable layouts, {calls} calls, "
        "microseconds; x daqp: ratio to raw daqp.Model on the same layout; "
        "x p16: lp's cost over its paper16 cost)"
    )
    print(
        f"{'n':>3s} {'lp build s':>10s} {'daqp traj':>9s} {'lp traj':>8s} {'x daqp':>6s} "
        f"{'x p16':>6s} {'daqp rand':>9s} {'lp rand':>8s} {'x daqp':>6s} {'x p16':>6s} "
        f"{'qp rand':>8s} {'x daqp':>6s}"
    )
    worst: dict[int, float] = {}
    builds = []
    for n in sizes:
        cfg = controllable_layout(n, seed=n)
        t0 = time.perf_counter()
        lp = ta.allocator("lp", cfg)
        build = time.perf_counter() - t0
        builds.append(build)
        qp = ta.allocator("qp", cfg)
        daqp = raw_daqp(cfg)
        traj, rand = trajectory_stream(cfg, calls), random_stream(cfg, calls)
        d_t, d_r = median_us(daqp, traj, args.repeat), median_us(daqp, rand, args.repeat)
        l_t, l_r = (
            median_us(lp.allocate, traj, args.repeat),
            median_us(lp.allocate, rand, args.repeat),
        )
        q_r = median_us(qp.allocate, rand, args.repeat)
        worst[n] = max(l_t / paper16_lp["trajectory"], l_r / paper16_lp["random"])
        print(
            f"{n:3d} {build:10.3f} {d_t:9.1f} {l_t:8.1f} {l_t / d_t:6.2f} "
            f"{l_t / paper16_lp['trajectory']:6.2f} {d_r:9.1f} {l_r:8.1f} {l_r / d_r:6.2f} "
            f"{l_r / paper16_lp['random']:6.2f} {q_r:8.1f} {q_r / d_r:6.2f}"
        )
    if 28 in worst and 64 in worst:
        NOW["lp 28 / 64 thrusters vs paper16, build"] = (
            f"{worst[28]:.2f}x / {worst[64]:.2f}x (the slower stream), "
            f"{max(builds) * 1e3:.0f} ms at most"
        )


def qp_size_table(args: argparse.Namespace) -> None:
    """qp on boxqp and on daqp against layout size, both streams, ratio to raw daqp."""
    sizes = (8, 16, 24, 28, 64) if args.quick else (8, 12, 16, 20, 24, 28, 40, 64)
    calls = max(200, args.calls // 2)
    print(
        f"\nqp per call on each exact backend against layout size (random controllable "
        f"layouts, {calls} calls, microseconds, x: ratio to raw daqp.Model; the default "
        "is boxqp up to 24 thrusters, daqp above)"
    )
    print(
        f"{'n':>3s} {'boxqp traj':>10s} {'x':>5s} {'daqp traj':>9s} {'x':>5s} "
        f"{'boxqp rand':>10s} {'x':>5s} {'daqp rand':>9s} {'x':>5s}"
    )
    for n in sizes:
        cfg = controllable_layout(n, seed=n)
        raw = raw_daqp(cfg)
        cells = []
        for W in (trajectory_stream(cfg, calls), random_stream(cfg, calls)):
            ref = median_us(raw, W, args.repeat)
            for backend in ("boxqp", "daqp"):
                t = median_us(ta.allocator("qp", cfg, backend=backend).allocate, W, args.repeat)
                cells.append(f"{t:{10 if backend == 'boxqp' else 9}.1f} {t / ref:5.2f}")
        print(f"{n:3d} " + " ".join(cells))


def saturated_table(args: argparse.Namespace, config: ta.ThrusterConfig, ref: dict) -> None:
    """Saturated demands against attainable ones, lp and qp defaults."""
    calls = args.calls
    att, sat = trajectory_stream(config, calls), saturated_stream(config, calls)
    rnd = random_stream(config, calls)
    print(f"\nsaturated demands ({args.config}, microseconds per call, {calls} calls)")
    print(f"{'':4s} {'attainable':>11s} {'saturated':>10s} {'x attain':>9s} {'x daqp':>7s}")
    for name in ("lp", "qp"):
        alloc = ta.allocator(name, config)
        a = median_us(alloc.allocate, att, args.repeat)
        s_ = median_us(alloc.allocate, sat, args.repeat)
        print(f"{name:4s} {a:11.1f} {s_:10.1f} {s_ / a:9.2f} {s_ / ref['trajectory']:7.2f}")
        if name == "lp":
            NOW["lp saturated vs attainable"] = f"{s_ / a:.2f}x"
    lp = ta.allocator("lp", config)
    out = rnd[np.linalg.norm(rnd, axis=1) > np.median(np.linalg.norm(rnd, axis=1)) * 3]
    if len(out) > 20:
        print(
            "lp, random out-of-reach demands only: "
            f"{median_us(lp.allocate, out, args.repeat):.1f} us"
        )


def limits_table(args: argparse.Namespace, config: ta.ThrusterConfig, ref: dict) -> None:
    """set_limits then allocate, per call, against allocate alone (the same run)."""
    rng = np.random.default_rng(4)
    traj = trajectory_stream(config, args.calls)
    highs = [config.f_max * rng.uniform(0.7, 1.0, config.n) for _ in range(len(traj))]
    names = config.names
    print(f"\nset_limits + allocate() per call ({args.config}, microseconds, trajectory)")
    print(f"{'':34s} {'allocate':>9s} {'set+alloc':>10s} {'now':>6s} {'goal':>6s}")
    ratios: dict[str, list[float]] = {}
    for name in ("lp", "qp"):
        plain = ta.allocator(name, config)
        alone = median_us(plain.allocate, traj, args.repeat)
        for label, change in (
            ("f_max array (derate)", lambda k: (None, highs[k % len(highs)])),
            (
                "one thruster off / back on",
                lambda k: (
                    {names[k // 2 % config.n]: 0.0},
                    {names[k // 2 % config.n]: 0.0 if k % 2 == 0 else 0.04},
                ),
            ),
        ):
            alloc = ta.allocator(name, config)
            it = iter(range(10**9))

            def step(w: np.ndarray, alloc=alloc, it=it, change=change) -> object:
                alloc.set_limits(*change(next(it)))
                return alloc.allocate(w)

            t = median_us(step, traj, args.repeat)
            ratios.setdefault(name, []).append(t / alone)
            print(f"{name:4s} {label:29s} {alone:9.1f} {t:10.1f} {t / alone:5.2f}x {'<= 2x':>6s}")
    _record_limits(ratios)


def _record_limits(ratios: dict[str, list[float]]) -> None:
    NOW["set_limits + allocate vs allocate"] = ", ".join(
        f"{name} {min(r):.2f}-{max(r):.2f}x" for name, r in ratios.items()
    )


def batch_equal(name: str, config: ta.ThrusterConfig, W: np.ndarray) -> int:
    """Rows of a batch that differ from allocate() in turn on a fresh allocator."""
    batch = ta.allocator(name, config).allocate_batch(W)
    one = ta.allocator(name, config)
    tol = (1e-6 if name == "qp" else 1e-8) * float(config.f_max.max())
    differ = 0
    for i, w in enumerate(W):
        a = one.allocate(w)
        same = batch.status[i] == a.status.value
        differ += not (same and np.allclose(batch.thrusts[i], a.thrusts, rtol=0, atol=tol))
    return differ


def batch_table(args: argparse.Namespace, config: ta.ThrusterConfig) -> None:
    """allocate_batch throughput, allocations per second (best of --repeat runs)."""
    k = args.wrenches or (20_000 if args.quick else 100_000)
    rng = np.random.default_rng(7)
    streams = {
        "attainable (random)": (
            config.D @ (rng.uniform(0, 0.6, (config.n, k)) * config.f_max[:, None])
        ).T,
        "attainable (trajectory)": trajectory_stream(config, k, seed=8),
        "20 % out of reach": random_stream(config, k, seed=9),
    }
    goals = {
        ("lp", "attainable (trajectory)"): 1e6,
        ("lp", "20 % out of reach"): 3e5,
        ("qp", "attainable (trajectory)"): 2e5,
        ("nullspace", "attainable (trajectory)"): 5e6,
        ("pinv", "attainable (trajectory)"): 5e6,
    }
    print(f"\nallocate_batch throughput ({args.config}, {k} wrenches, allocations per second)")
    print(f"{'':10s} {'stream':24s} {'now':>12s} {'goal':>12s} {'rows != allocate()':>19s}")
    rates: dict[tuple[str, str], float] = {}
    for name in ("lp", "qp", "pinv", "nullspace"):
        alloc = ta.allocator(name, config)
        alloc.allocate_batch(streams["20 % out of reach"][:50])  # compiles the batch loop
        for label, W in streams.items():
            best = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                alloc.allocate_batch(W)
                best = min(best, time.perf_counter() - t0)
            goal = goals.get((name, label))
            rates[name, label] = k / best
            differ = batch_equal(name, config, W[:2000])
            print(
                f"{name:10s} {label:24s} {k / best:12,.0f} "
                f"{'' if goal is None else f'>= {goal:,.0f}':>12s} {differ:>11d} of 2000"
            )
    _record_batches(rates)


def _record_batches(rates: dict[tuple[str, str], float]) -> None:
    t, out = "attainable (trajectory)", "20 % out of reach"
    NOW["batch lp trajectory / 20 % out of reach"] = (
        f"{rate(rates['lp', t])} / {rate(rates['lp', out])}"
    )
    NOW["batch qp / nullspace"] = f"{rate(rates['qp', t])} / {rate(rates['nullspace', t])}"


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
    parser.add_argument(
        "--quick", action="store_true", help="skip the slow backends, shorter runs"
    )
    parser.add_argument(
        "--wrenches",
        type=int,
        default=0,
        help="rows per allocate_batch call (default 100000, 20000 with --quick)",
    )
    parser.add_argument(
        "--only",
        default="backends,sizes,qpsizes,saturated,limits,batch",
        help="comma-separated sections to run",
    )
    args = parser.parse_args()
    if args.quick:
        args.calls = min(args.calls, 1000)
    config = ta.load_config(args.config)
    t0 = time.perf_counter()
    ta.allocator("lp", config)
    print(
        f"first lp build in this process (imports numba, loads or compiles the kernel): "
        f"{time.perf_counter() - t0:.2f} s"
    )
    daqp = raw_daqp(config)
    ref = {
        "random": median_us(daqp, random_stream(config, args.calls), args.repeat),
        "trajectory": median_us(daqp, trajectory_stream(config, args.calls), args.repeat),
    }
    lp = ta.allocator("lp", config)
    lp16 = {
        "random": median_us(lp.allocate, random_stream(config, args.calls), args.repeat),
        "trajectory": median_us(lp.allocate, trajectory_stream(config, args.calls), args.repeat),
    }
    print(
        f"raw daqp.Model update+solve ({args.config}): {ref['random']:.1f} us (random), "
        f"{ref['trajectory']:.1f} us (trajectory); lp default: {lp16['random']:.1f} us "
        f"({lp16['random'] / ref['random']:.2f}x), {lp16['trajectory']:.1f} us "
        f"({lp16['trajectory'] / ref['trajectory']:.2f}x)"
    )
    NOW["lp, trajectory / random stream"] = (
        f"{lp16['trajectory'] / ref['trajectory']:.2f}x / {lp16['random'] / ref['random']:.2f}x "
        "raw daqp"
    )
    only = set(args.only.split(","))
    if "backends" in only:
        backend_table(args, config, ref)
    if "sizes" in only:
        size_table(args, lp16)
    if "qpsizes" in only:
        qp_size_table(args)
    if "saturated" in only:
        saturated_table(args, config, ref)
    if "limits" in only:
        limits_table(args, config, ref)
    if "batch" in only:
        batch_table(args, config)
    summary_table()


if __name__ == "__main__":
    main()

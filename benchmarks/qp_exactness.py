"""How far each QP backend's ``qp`` thrusts are from daqp's, on the conformance demands.

For every layout and demand of ``tests/allocators/test_conformance.py`` (paper16 and
three random layouts, 245 demands, half of the random ones out of reach) the ``qp``
allocator is built on each backend without fallbacks, with the backend's KKT polish
(``solvers/polish.py``) on and off, and its thrusts are compared with the ``qp``
allocator on daqp (exact active set). Printed per backend: the largest difference in
units of ``f_max``, the rows over 1e-6 ``f_max``, the rows the backend did not answer,
the rows whose answer was certified (``Solution.error_bound``, solving the same QP
through the backend directly), the largest certified bound, the microseconds per
``allocate()`` call over the demands, and the microseconds the polish alone takes on
the backend's own answer to that QP (best of three passes). Then the backends' own
answers to the same QP lifted to a well-conditioned one (the wrench residual as
variables with equality rows). Last, the cost of an
``allocate()`` call on ``bench_allocators.py``'s random paper16 stream, the polish off
and on, measured alternately in the same process.

Run: ``python benchmarks/qp_exactness.py [--backends highs,clarabel,osqp] [--settings JSON]``
(``--settings``: solver settings per backend, to try tolerances on the backends' own
answers).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import thrustalloc as ta
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.solvers import QP, SolverStatus, get_backend
from thrustalloc.solvers.polish import KktPolish

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path[:0] = [str(TESTS), str(TESTS / "allocators")]
from bench_allocators import median_us, random_stream  # noqa: E402
from test_conformance import LAYOUTS, demands, layouts  # noqa: E402  (the test's own demands)


def thrusts(
    backend: str, layout: str, polish: bool, extra: dict | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """The qp thrusts on one backend (NaN rows where it gave none), who answered, us/call."""
    cfg = layouts()[layout]
    settings = {} if backend == "daqp" else {"kkt_polish": polish, **(extra or {})}
    alloc = ta.allocator("qp", cfg, backend=backend, fallbacks=(), solver_settings=settings)
    rows, answered = [], []
    t0 = time.perf_counter()
    for w in demands(layout):
        result = alloc.allocate(w)
        ok = result.backend == backend and result.status is not ta.Status.FAILED
        rows.append(result.thrusts / cfg.f_max if ok else np.full(cfg.n, np.nan))
        answered.append(ok)
    us = (time.perf_counter() - t0) / len(answered) * 1e6
    return np.array(rows), np.array(answered), us


def certified(backend: str, layout: str) -> tuple[int, float, float]:
    """Rows the backend's polish certified, the largest bound, and us per polish.

    The same QP as the allocator's, solved through the backend directly; the polish is
    timed alone (best of three passes) on the backend's own answers.
    """
    cfg = layouts()[layout]
    wv, f_ref = wrench_weights(cfg), cfg.f_max.max()
    M = (wv / f_ref)[:, None] * cfg.D * cfg.f_max
    P = 2.0 * (M.T @ M + 1e-6 * np.eye(cfg.n))
    P = 0.5 * (P + P.T)
    lb, ub = cfg.f_min / cfg.f_max, np.ones(cfg.n)
    qp = QP(P, np.zeros(cfg.n), lb=lb, ub=ub)
    costs = [-2.0 * M.T @ (wv * C / f_ref) for C in demands(layout)]
    prepared = get_backend(backend).prepare(qp)
    bounds = np.array([prepared.solve(q=q).error_bound for q in costs])
    own = get_backend(backend).prepare(qp, kkt_polish=False)
    answers = [(own.solve(q=q).x, q) for q in costs]
    polish, best = KktPolish(P), np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for x, q in answers:
            polish.polish(x, q, lb, ub)
        best = min(best, (time.perf_counter() - t0) / len(answers) * 1e6)
    done = np.isfinite(bounds)
    return int(done.sum()), float(np.max(bounds[done], initial=0.0)), best


def lifted(backend: str, layout: str) -> tuple[float, int, int]:
    """The backend's own answers (no polish) to the same QP written with ``r = M u - b``.

    Variables ``(u, r)``, cost ``eps |u|^2 + |r|^2`` (so ``P = 2 diag(eps, 1)``, well
    conditioned), rows ``M u - r = b``: the same minimiser ``u``. Returns the largest
    difference from daqp's ``u`` on the allocator's problem, the rows over 1e-6 and the
    rows not answered.
    """
    cfg = layouts()[layout]
    n, wv, f_ref = cfg.n, wrench_weights(cfg), cfg.f_max.max()
    M = (wv / f_ref)[:, None] * cfg.D * cfg.f_max
    P = 2.0 * (M.T @ M + 1e-6 * np.eye(n))
    P = 0.5 * (P + P.T)
    lb, ub = cfg.f_min / cfg.f_max, np.ones(n)
    ref = get_backend("daqp").prepare(QP(P, np.zeros(n), lb=lb, ub=ub))
    big = QP(
        2.0 * np.diag(np.r_[np.full(n, 1e-6), np.ones(6)]),
        np.zeros(n + 6),
        A_eq=np.hstack([M, -np.eye(6)]),
        b_eq=np.zeros(6),
        lb=np.r_[lb, np.full(6, -np.inf)],
        ub=np.r_[ub, np.full(6, np.inf)],
    )
    own = get_backend(backend).prepare(big, kkt_polish=False)
    worst, over, missing = 0.0, 0, 0
    for C in demands(layout):
        b = wv * C / f_ref
        sol = own.solve(b_eq=b)
        if sol.status is not SolverStatus.OPTIMAL:
            missing += 1
            continue
        diff = float(np.abs(sol.x[:n] - ref.solve(q=-2.0 * M.T @ b).x).max())
        worst, over = max(worst, diff), over + (diff > 1e-6)
    return worst, over, missing


def call_cost(backend: str, calls: int = 1000) -> tuple[float, float]:
    """us per ``allocate()`` on paper16's random stream, the polish off and on.

    The stream of ``bench_allocators.py``; the two allocators alternate, best of three.
    """
    cfg = ta.load_config("paper16")
    stream = random_stream(cfg, calls)
    allocs = [
        ta.allocator("qp", cfg, backend=backend, fallbacks=(), solver_settings={"kkt_polish": p})
        for p in (False, True)
    ]
    best = [np.inf, np.inf]
    for _ in range(3):
        for k, alloc in enumerate(allocs):
            best[k] = min(best[k], median_us(alloc.allocate, stream, 1))
    return best[0], best[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", default="highs,clarabel,osqp")
    parser.add_argument(
        "--settings",
        default="{}",
        help='solver settings per backend, JSON: {"osqp": {"eps_abs": 1e-12}}',
    )
    args = parser.parse_args()
    extra = json.loads(args.settings)
    ref = {layout: thrusts("daqp", layout, False)[0] for layout in LAYOUTS}
    total = sum(len(r) for r in ref.values())
    print(f"{total} conformance demands on {', '.join(LAYOUTS)}; differences in f_max")
    print(
        f"{'backend':10s} {'polish':6s} {'max |du|':>9s} {'>1e-6':>6s} {'no answer':>9s} "
        f"{'certified':>9s} {'max bound':>9s} {'us/call':>8s} {'polish us':>9s}"
    )
    for backend in args.backends.split(","):
        for polish in (False, True):
            worst, over, missing, us = 0.0, 0, 0, []
            for layout in LAYOUTS:
                got, answered, t = thrusts(backend, layout, polish, extra.get(backend))
                diff = np.abs(got - ref[layout]).max(axis=1)
                worst = max(worst, float(np.nanmax(diff, initial=0.0)))
                over += int(np.sum(diff[answered] > 1e-6))
                missing += int(np.sum(~answered))
                us.append(t)
            cert, bound, polish_us = "-", "-", "-"
            if polish:
                counts = [certified(backend, layout) for layout in LAYOUTS]
                cert = str(sum(c[0] for c in counts))
                bound = f"{max(c[1] for c in counts):.1e}"
                polish_us = f"{np.mean([c[2] for c in counts]):.1f}"
            print(
                f"{backend:10s} {'on' if polish else 'off':6s} {worst:9.1e} {over:6d} "
                f"{missing:9d} {cert:>9s} {bound:>9s} {np.mean(us):8.0f} {polish_us:>9s}"
            )
    print("\nthe backends' own answers to the lifted QP (r = M u - b as rows), no polish")
    for backend in args.backends.split(","):
        runs = [lifted(backend, layout) for layout in LAYOUTS]
        print(
            f"{backend:10s} max |du| {max(r[0] for r in runs):.1e}, "
            f"{sum(r[1] for r in runs)} rows over 1e-6, {sum(r[2] for r in runs)} not answered"
        )
    print("\nus per allocate() on paper16's random stream (bench_allocators.py), best of 3")
    for backend in args.backends.split(","):
        off, on = call_cost(backend)
        print(f"{backend:10s} own {off:7.1f}  polished {on:7.1f}  (+{on - off:.1f})")


if __name__ == "__main__":
    main()

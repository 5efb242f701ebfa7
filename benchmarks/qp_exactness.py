"""How far each QP backend's ``qp`` thrusts are from daqp's, on the conformance demands.

For every layout and demand of ``tests/allocators/test_conformance.py`` (paper16 and
three random layouts, 245 demands, half of the random ones out of reach) the ``qp``
allocator is built on each backend without fallbacks, with the backend's KKT polish
(``solvers/polish.py``) on and off, and its thrusts are compared with the ``qp``
allocator on daqp (exact active set). Printed per backend: the largest difference in
units of ``f_max``, the rows over 1e-6 ``f_max``, the rows the backend did not answer,
the rows whose answer was certified (``Solution.error_bound``, solving the same QP
through the backend directly), the largest certified bound, and the microseconds per
``allocate()`` call over the demands.

Run: ``python benchmarks/qp_exactness.py [--backends highs,clarabel,osqp]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import thrustalloc as ta
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.solvers import QP, get_backend

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path[:0] = [str(TESTS), str(TESTS / "allocators")]
from test_conformance import LAYOUTS, demands, layouts  # noqa: E402  (the test's own demands)


def thrusts(backend: str, layout: str, polish: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """The qp thrusts on one backend (NaN rows where it gave none), who answered, us/call."""
    cfg = layouts()[layout]
    settings = {} if backend == "daqp" else {"kkt_polish": polish}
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


def certified(backend: str, layout: str) -> tuple[int, float]:
    """Rows whose answer the backend's polish certified, and the largest bound."""
    cfg = layouts()[layout]
    wv, f_ref = wrench_weights(cfg), cfg.f_max.max()
    M = (wv / f_ref)[:, None] * cfg.D * cfg.f_max
    P = 2.0 * (M.T @ M + 1e-6 * np.eye(cfg.n))
    P = 0.5 * (P + P.T)
    qp = QP(P, np.zeros(cfg.n), lb=cfg.f_min / cfg.f_max, ub=np.ones(cfg.n))
    prepared = get_backend(backend).prepare(qp)
    bounds = [prepared.solve(q=-2.0 * M.T @ (wv * C / f_ref)).error_bound for C in demands(layout)]
    done = np.isfinite(bounds)
    return int(done.sum()), float(np.max(np.array(bounds)[done], initial=0.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", default="highs,clarabel,osqp")
    args = parser.parse_args()
    ref = {layout: thrusts("daqp", layout, False)[0] for layout in LAYOUTS}
    total = sum(len(r) for r in ref.values())
    print(f"{total} conformance demands on {', '.join(LAYOUTS)}; differences in f_max")
    print(
        f"{'backend':10s} {'polish':6s} {'max |du|':>9s} {'>1e-6':>6s} {'no answer':>9s} "
        f"{'certified':>9s} {'max bound':>9s} {'us/call':>8s}"
    )
    for backend in args.backends.split(","):
        for polish in (False, True):
            worst, over, missing, us = 0.0, 0, 0, []
            for layout in LAYOUTS:
                got, answered, t = thrusts(backend, layout, polish)
                diff = np.abs(got - ref[layout]).max(axis=1)
                worst = max(worst, float(np.nanmax(diff, initial=0.0)))
                over += int(np.sum(diff[answered] > 1e-6))
                missing += int(np.sum(~answered))
                us.append(t)
            cert, bound = ("-", "-")
            if polish:
                counts = [certified(backend, layout) for layout in LAYOUTS]
                cert = str(sum(c for c, _ in counts))
                bound = f"{max(b for _, b in counts):.1e}"
            print(
                f"{backend:10s} {'on' if polish else 'off':6s} {worst:9.1e} {over:6d} "
                f"{missing:9d} {cert:>9s} {bound:>9s} {np.mean(us):8.0f}"
            )


if __name__ == "__main__":
    main()

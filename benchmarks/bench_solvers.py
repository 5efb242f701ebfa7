"""Hot-path timing of every available solver backend.

For a fixed random 6x16 LP (min c@x, A_eq x = b_eq, 0 <= x <= ub) and a box-bounded QP
with P = D^T D + 1e-6 I (D of rank 6), time ``Prepared.solve`` over many random
right-hand sides (LP: b_eq; QP: q) and print median / p90 microseconds per solve,
plus the worst disagreement with a reference (HiGHS through scipy for the LP
objective, DAQP for the QP minimiser).

Usage::

    python benchmarks/bench_solvers.py [--n 16] [--m 6] [--samples 2000] [--seed 0]
                                       [--matrix A.npy] [--backends daqp,highs]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import linprog

from thrustalloc.solvers import LP, QP, SolverStatus, available_backends, get_backend

# cvxpy and qpsolvers rebuild a lot per call: fewer samples keep the run short
_SLOW_PREFIXES = ("cvxpy:", "qpsolvers:")
# and no backend gets more than this many seconds
_BUDGET_S = 10.0


def _time_backend(name, problem, updates, key, samples):
    prepared = get_backend(name).prepare(problem)
    prepared.solve()  # first solve may do one-off work (cvxpy compiles here)
    count = min(samples, 200) if name.startswith(_SLOW_PREFIXES) else samples
    times = []
    sols = []
    deadline = time.perf_counter() + _BUDGET_S
    for i in range(count):
        t0 = time.perf_counter()
        sol = prepared.solve(**{key: updates[i]})
        t1 = time.perf_counter()
        times.append(t1 - t0)
        sols.append(sol)
        if t1 > deadline:
            break
    return np.array(times) * 1e6, sols


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--m", type=int, default=6)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--matrix", help="a .npy file with the (m, n) equality matrix")
    ap.add_argument("--backends", help="comma-separated backend names (default: all)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    if args.matrix:
        A = np.load(args.matrix)
        m, n = A.shape
    else:
        m, n = args.m, args.n
        A = rng.standard_normal((m, n))
    ub = np.ones(n)
    c = 1.0 + 0.1 * rng.random(n)
    b_list = [A @ (rng.random(n) * ub) for _ in range(args.samples)]
    lp = LP(c, A_eq=A, b_eq=b_list[0], lb=np.zeros(n), ub=ub)
    D = rng.standard_normal((min(6, n), n))
    P = D.T @ D + 1e-6 * np.eye(n)
    q_list = [D.T @ rng.standard_normal(D.shape[0]) for _ in range(args.samples)]
    qp = QP(P, q_list[0], lb=np.zeros(n), ub=ub)

    lp_ref = [
        linprog(c, A_eq=A, b_eq=b, bounds=list(zip(lp.lb, ub)), method="highs").fun
        for b in b_list[:200]
    ]
    qp_ref_prep = get_backend("daqp").prepare(qp) if "daqp" in available_backends() else None
    qp_ref = [qp_ref_prep.solve(q=q).x for q in q_list[:200]] if qp_ref_prep else None

    wanted = args.backends.split(",") if args.backends else None
    print(
        f"n={n} m_eq={m} samples={args.samples} (cvxpy/qpsolvers: 200; at most "
        f"{_BUDGET_S:.0f} s per backend)",
        flush=True,
    )
    header = (
        f"{'kind':4} {'backend':22} {'median us':>10} {'p90 us':>10} {'fails':>6} "
        f"{'worst err':>10} {'count':>6}"
    )
    print(header)
    print("-" * len(header))
    for kind, problem, updates, key in (("lp", lp, b_list, "b_eq"), ("qp", qp, q_list, "q")):
        for name in available_backends(kind):
            if wanted and name not in wanted:
                continue
            us, sols = _time_backend(name, problem, updates, key, args.samples)
            fails = sum(s.status is not SolverStatus.OPTIMAL for s in sols)
            if kind == "lp":
                errs = [abs(s.objective - r) / max(1.0, abs(r)) for s, r in zip(sols, lp_ref)]
            else:
                errs = [np.max(np.abs(s.x - r)) for s, r in zip(sols, qp_ref or [])]
            worst = np.nanmax(errs) if errs else np.nan
            mark = " (approximate)" if get_backend(name).approximate else ""
            print(
                f"{kind:4} {name:22} {np.median(us):10.1f} {np.percentile(us, 90):10.1f} "
                f"{fails:6d} {worst:10.2e} {len(us):6d}{mark}",
                flush=True,
            )


if __name__ == "__main__":
    main()

"""The C answers against scipy's HiGHS linprog, set up here from the layout alone.

Attainable demands: the least fuel ``min sum F  s.t.  D F = C, limits`` (the C code breaks
ties by a 1e-9 relative perturbation of the weights, so its fuel is within that of the
least). Out of reach: the least weighted L1 error ``sum_i wv_i |(D F - C)_i|`` (torque
rows divided by the layout's length), and the least fuel with at most the error the C
answer has. Huge demands: the least weighted L1 error of the demand itself, within the
saturated answer's certificate tolerance. With random per-cycle limits.
"""

from __future__ import annotations

import numpy as np
import pytest
from flight_cases import LAYOUTS, demands, layout, needs_cc, random_limits
from scipy.optimize import linprog

from thrustalloc.allocators.certificate import SATURATED_RTOL
from thrustalloc.diagnostics import characteristic_length
from thrustalloc.flight import FlightAllocator

pytestmark = needs_cc

TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def least_fuel(D, C, lo, hi):
    res = linprog(
        np.ones(D.shape[1]),
        A_eq=D,
        b_eq=C,
        bounds=list(zip(lo, hi, strict=True)),
        method="highs",
        options=TIGHT,
    )
    return res.fun if res.status == 0 else None


def elastic(D, C, lo, hi, wv, error=None):
    """Least weighted L1 error (error None), or least fuel with at most ``error``.

    Returns the optimum and, for the least fuel, the marginal of the error bound (fuel per
    unit of error allowed: far out of reach it can be 10^4 and more).
    """
    n = D.shape[1]
    A = np.hstack([D, -np.eye(6), np.eye(6)])
    weights = np.concatenate([wv, wv])
    bounds = list(zip(lo, hi, strict=True)) + [(0, None)] * 12
    if error is None:
        c = np.concatenate([np.zeros(n), weights])
        res = linprog(c, A_eq=A, b_eq=C, bounds=bounds, method="highs", options=TIGHT)
        assert res.status == 0, res.message
        return res.fun, 0.0
    c = np.concatenate([np.ones(n), np.zeros(12)])
    A_ub = np.concatenate([np.zeros(n), weights])[None, :]
    res = linprog(
        c, A_ub=A_ub, b_ub=[error], A_eq=A, b_eq=C, bounds=bounds, method="highs", options=TIGHT
    )
    assert res.status == 0, res.message
    return res.fun, float(res.ineqlin.marginals[0])


@pytest.mark.parametrize("name", LAYOUTS)
def test_least_fuel_and_nearest_wrench_agree_with_highs(name):
    cfg = layout(name)
    rng = np.random.default_rng(cfg.n + 7)
    fa = FlightAllocator(cfg)
    L = characteristic_length(cfg)
    wv = np.array([1 / L] * 3 + [1.0] * 3)
    huge = 10.0 * float((np.abs(cfg.D) @ cfg.f_max).max())
    f_ref = float(cfg.f_max.max())
    seen = {"optimal": 0, "saturated": 0}
    for block in range(8):
        lo, hi = (cfg.f_min, cfg.f_max) if block == 0 else random_limits(cfg, rng)
        fa.set_limits(lo, hi)
        W, kinds = demands(cfg, 25, rng, lo, hi)
        for w, kind in zip(W, kinds, strict=True):
            a = fa.allocate(w)
            size = np.abs(w).max()
            far = size > huge  # held to the certificate for the demand itself
            target = w * (huge / size) if far else w
            best = least_fuel(cfg.D, target, lo, hi)
            if a.status.value == "optimal":
                assert best is not None, f"{kind}: C optimal, HiGHS finds no thrusts"
                assert abs(a.fuel - best) <= 2e-9 * best + 1e-9 * f_ref, kind
            else:
                assert a.status.value == "saturated", kind
                if far:  # the nearest to the demand, within the certificate's tolerance
                    e_star, _ = elastic(cfg.D, w, lo, hi, wv)
                    e_c = float(wv @ np.abs(cfg.D @ a.thrusts - w))
                    assert e_c <= e_star * (1 + 1e-9) + SATURATED_RTOL * (e_c + f_ref), kind
                    assert e_c >= e_star * (1 - 1e-9), kind
                    seen[a.status.value] += 1
                    continue
                e_star, _ = elastic(cfg.D, target, lo, hi, wv)
                e_c = float(wv @ np.abs(cfg.D @ a.thrusts - target))
                assert e_c <= e_star * (1 + 1e-9) + 2e-9 * f_ref, kind
                assert e_c >= e_star * (1 - 1e-9) - 2e-9 * f_ref, kind
                assert best is None or e_star < 1e-7 * f_ref, kind
                fuel, lam = elastic(cfg.D, target, lo, hi, wv, error=e_c)
                # the least fuel at an error bound moves by lam per unit of the bound, and
                # the library's bound has a slack of 1e-9 f_ref (HiGHS's tolerances alike)
                assert abs(a.fuel - fuel) <= 1e-8 * fuel + (1 + abs(lam)) * 2e-9 * f_ref, kind
            seen[a.status.value] += 1
    assert seen["optimal"] > 40 and seen["saturated"] > 40

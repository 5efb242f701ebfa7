"""lp on the attainable boundary: the exact least fuel, whatever the call history."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta

TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def small_layout(seed: int, n: int = 20) -> ta.ThrusterConfig:
    """Millinewton thrusters, half of them with a minimum thrust."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    f_max = rng.uniform(5e-4, 2e-3, n)
    f_min = np.where(rng.random(n) < 0.5, 0.2 * f_max, 0.0)
    return ta.ThrusterConfig(
        names=[f"R{i}" for i in range(n)],
        positions=rng.uniform(-1, 1, (n, 3)),
        directions=d,
        f_max=f_max,
        f_min=f_min,
    )


def boundary_demands(cfg: ta.ThrusterConfig, k: int, seed: int) -> np.ndarray:
    """Demands at 1 - 1e-6 .. 1 - 1e-12 of the way to the boundary (all attainable)."""
    rng = np.random.default_rng(seed)
    c0 = cfg.D @ (0.5 * (cfg.f_min + cfg.f_max))
    bounds = [*zip(cfg.f_min, cfg.f_max), (0, None)]
    out = []
    while len(out) < k:
        d = rng.normal(size=6)
        d /= np.linalg.norm(d)
        A = np.hstack([cfg.D, -d[:, None]])
        cost = np.r_[np.zeros(cfg.n), -1.0]
        res = linprog(cost, A_eq=A, b_eq=c0, bounds=bounds, method="highs", options=TIGHT)
        if res.status == 0:
            out.append(c0 + (1 - 10.0 ** -rng.uniform(6, 12)) * res.x[-1] * d)
    return np.array(out)


@pytest.mark.parametrize("seed", range(3))
def test_boundary_demands_get_the_exact_least_fuel_in_any_order(seed):
    cfg = small_layout(seed)
    W = boundary_demands(cfg, 60, seed)
    a, b = ta.allocator("lp", cfg), ta.allocator("lp", cfg)
    ahead = [a.allocate(w) for w in W]
    back = [b.allocate(w) for w in W[::-1]][::-1]
    batch = ta.allocator("lp", cfg).allocate_batch(W)
    bounds = list(zip(cfg.f_min, cfg.f_max))
    for i, w in enumerate(W):
        ref = linprog(
            np.ones(cfg.n), A_eq=cfg.D, b_eq=w, bounds=bounds, method="highs", options=TIGHT
        )
        assert ref.status == 0
        for ans in (ahead[i], back[i], batch[i]):
            assert ans.status is ta.Status.OPTIMAL, ans.message
            assert ans.fuel == pytest.approx(ref.fun, rel=1e-9), (i, ans.backend)


def test_huge_rows_in_a_batch_raise_no_warning(paper16):
    W = np.array([[1.7e308] * 6, [-1.7e308, 1.7e308] * 3, [0, 0, 0, 1e300, 0, 0]])
    for name in ta.available_allocators():
        batch = ta.allocator(name, paper16).allocate_batch(W)  # warnings are errors here
        assert np.isfinite(batch.thrusts).all()
        assert list(batch.status) == [
            ta.allocator(name, paper16).allocate(w).status.value for w in W
        ]

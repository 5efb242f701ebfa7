"""The verdict recognises a correct saturated answer just outside the attainable set.

An exact LP backend's answer to a demand slightly out of reach is the least-L1-error
command; the allocator's verdict must certify it as out of reach on its own (no
fallback needed), or the answer is thrown away and, with no other backend, the call
fails. Demands: ``c0 + s t d`` with ``t`` the largest attainable step along ``d`` from
the wrench of mid-range thrusts (an independent LP), for ``s = 1 + 1e-5 .. 1 + 1e-1``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta

TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def _pairs(seed: int, n: int, f_max: float) -> ta.ThrusterConfig:
    rng = np.random.default_rng(seed)
    half = rng.normal(size=(n // 2, 3))
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    p = rng.uniform(-1, 1, size=(n // 2, 3))
    return ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(n)),
        positions=np.vstack([p, p]),
        directions=np.vstack([half, -half]),
        f_max=f_max * rng.uniform(0.5, 2.0, n),
    )


LAYOUTS = {"paper16": ta.load_config("paper16"), "pairs14-1e3N": _pairs(11, 14, 1e3)}


def just_outside(cfg: ta.ThrusterConfig, count: int, seed: int) -> list[tuple[float, np.ndarray]]:
    rng = np.random.default_rng(seed)
    centre = cfg.D @ (0.5 * (cfg.f_min + cfg.f_max))
    n = cfg.n
    out = []
    for k in range(count):
        d = rng.normal(size=6)
        d /= np.linalg.norm(d)
        res = linprog(
            np.r_[np.zeros(n), -1.0],
            A_eq=np.hstack([cfg.D, -d[:, None]]),
            b_eq=centre,
            bounds=[(lo, hi) for lo, hi in zip(cfg.f_min, cfg.f_max)] + [(0, None)],
            method="highs",
            options=TIGHT,
        )
        assert res.status == 0
        s = 1 + 10.0 ** -(1 + k % 5)  # 1e-1 .. 1e-5 outside
        out.append((s, centre + s * res.x[-1] * d))
    return out


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("backend", ["simplex", "highs"])
def test_an_exact_saturated_answer_is_certified_without_a_fallback(
    layout: str, backend: str
) -> None:
    cfg = LAYOUTS[layout]
    alone = ta.allocator("lp", cfg, backend=backend, fallbacks=())
    bad = []
    for s, w in just_outside(cfg, 40, seed=3):
        a = alone.allocate(w)
        if a.status is not ta.Status.SATURATED:
            bad.append(f"s = {s:g}: {a.status} {a.message[:160]}")
    assert not bad, f"{len(bad)} of 40 demands just out of reach not certified: {bad[:3]}"


def test_the_compiled_met_test_is_the_verdicts(paper16):
    """scaled_met (qp's hot path) answers as Verdict.met, in both norms, near the edges."""
    from thrustalloc.allocators._qp_kernel import scaled_met
    from thrustalloc.allocators.verdict import Verdict

    rng = np.random.default_rng(11)
    scale = np.asarray(paper16.f_max)
    wv = np.array([2.0] * 3 + [1.0] * 3)
    for norm in ("inf", "2"):
        v = Verdict(paper16, paper16.f_min, paper16.f_max, row_weights=wv, norm=norm)
        C = v.packed(scale)
        out = np.empty(paper16.n)
        agree = {True: 0, False: 0}
        for _ in range(3000):
            u = rng.uniform(-0.05, 1.05, paper16.n) if rng.random() < 0.3 else rng.random(16)
            w = paper16.D @ (u * scale) + rng.normal(0, v.tol, 6) * rng.choice([0.1, 1, 3])
            if rng.random() < 0.05:
                u[rng.integers(16)] = np.nan
            got = bool(scaled_met(u, w, C, out))
            assert got == v.met(u * scale, w), (norm, u, w)
            agree[got] += 1
        assert min(agree.values()) > 100  # both answers were exercised

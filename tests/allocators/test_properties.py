"""Property tests: every allocator and exact backend, on random layouts and demands.

Layouts: 6 to 30 thrusters, ``f_max`` from 1e-3 to 1e3 N, some with ``f_min > 0``,
some that do not positively span the wrench space (all thrusters on one side, or all
in a plane). Demands: zero, tiny and subnormal, inside, on the box faces (``D F`` with
``F`` at its bounds), on the attainable boundary found by an independent LP and scaled
slightly inside and outside it, far out of reach, and huge (up to ``1.7e308``).

Properties (references are independent: ``scipy.optimize.linprog`` with HiGHS and
``scipy.optimize.lsq_linear``):

* ``optimal`` or ``saturated``: thrusts finite and within the limits (``LIMIT_RTOL``);
* ``optimal``: the wrench error is within the documented bound (``WRENCH_RTOL`` of the
  wrench scale in every component; qp: ``residual_tol`` on the weighted norm);
* ``saturated``: the independent LP does not meet the demand (to 5 % of lp's bound),
  except within 1e-9 of the boundary, where either verdict can be right;
* ``lp``: fuel is no more than the least fuel of the wrench it achieves (1e-6
  relative); when saturated below the huge-demand cap, its weighted L1 error is the
  least attainable;
* ``qp`` saturated: its least-squares error is within the regularisation of the least
  attainable one;
* ``out_of_limits`` means a thrust really is outside the limits; ``lp`` and ``qp``
  never answer ``out_of_limits`` or ``failed`` on these demands;
* a huge demand gets the saturated answer of its direction.

Examples are derandomised (deterministic). ``THRUSTALLOC_LONG=1`` runs many more.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import exact_cases
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, lsq_linear

import thrustalloc as ta
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.allocators.base import HUGE_FACTOR
from thrustalloc.allocators.verdict import WRENCH_RTOL, wrench_scale

LONG = os.environ.get("THRUSTALLOC_LONG", "") not in ("", "0")

#: Examples (layouts) per allocator and backend; each example allocates ~16 demands.
EXAMPLES = 200 if LONG else 6
#: The same for backends whose calls cost milliseconds (cvxpy).
SLOW_EXAMPLES = 40 if LONG else 2

#: ``optimal`` means ``max_j |(D F - C)_j| <= WRENCH_RTOL * wrench_scale`` (lp, pinv,
#: nullspace) or ``|Wv (D F - C)|_2 <= residual_tol * f_ref`` (qp), as documented in
#: :mod:`thrustalloc.allocators.verdict`.
#: Relative slack on the LP references (fuel, least error).
LP_RTOL = 1e-6
#: Absolute slack on the least weighted L1 error, ``f_ref`` units (solver tolerances
#: are 1e-9 per row and per bound).
L1_ATOL = 5e-8

#: The references' HiGHS tolerances (scipy's defaults, 1e-7, let a demand 1e-6 outside
#: the attainable set look reachable).
TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}

PROFILE = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    database=None,
    deadline=None,
    # no shrinking: one example allocates many demands, so shrinking costs minutes;
    # the failing example and the demand are printed as they are
    phases=[Phase.explicit, Phase.generate],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


# ---------------------------------------------------------------------------- layouts
@dataclass(frozen=True)
class LayoutSpec:
    seed: int
    n: int
    kind: str  # "random", "pairs", "halfspace", "planar"
    scale_exp: float  # f_max ~ 10**scale_exp
    spread: bool  # thrusters of different f_max
    f_min_frac: float  # 0: no minimum thrust
    size_exp: float  # positions in a box of 10**size_exp m


def build_layout(spec: LayoutSpec) -> ta.ThrusterConfig:
    rng = np.random.default_rng(spec.seed)
    n = spec.n
    if spec.kind == "pairs":  # opposed pairs at one point: D 1 = 0, positively spanning
        half = rng.normal(size=((n + 1) // 2, 3))
        dirs = np.vstack([half, -half])[:n]
        p = rng.uniform(-1, 1, size=((n + 1) // 2, 3))
        pos = np.vstack([p, p])[:n]
    else:
        dirs = rng.normal(size=(n, 3))
        pos = rng.uniform(-1, 1, size=(n, 3))
        if spec.kind == "halfspace":  # no thruster pushes along -z: not spanning
            dirs[:, 2] = np.abs(dirs[:, 2]) + 0.05
        elif spec.kind == "planar":  # all in the plane z = 0: D has rank 3
            dirs[:, 2] = 0.0
            pos[:, 2] = 0.0
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pos *= 10.0**spec.size_exp
    f_max = 10.0**spec.scale_exp * (rng.uniform(0.5, 2.0, n) if spec.spread else np.ones(n))
    f_min = np.zeros(n)
    if spec.f_min_frac > 0:
        some = rng.random(n) < 0.5
        f_min[some] = spec.f_min_frac * f_max[some]
    return ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(n)),
        positions=pos,
        directions=dirs,
        f_max=f_max,
        f_min=f_min,
    )


layout_specs = st.builds(
    LayoutSpec,
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(6, 30),
    kind=st.sampled_from(["random", "pairs", "halfspace", "planar"]),
    scale_exp=st.floats(-3, 3),
    spread=st.booleans(),
    f_min_frac=st.sampled_from([0.0, 0.0, 0.05, 0.3]),
    size_exp=st.floats(-1, 1),
)


# ---------------------------------------------------------------------------- references
class Reference:
    """Independent answers for one layout, in the allocators' scaled units.

    Thrusts scaled by ``f_max`` (``u = F / f_max``), wrench rows weighted by
    ``Wv = [1/L]*3 + [1]*3`` and divided by ``f_ref``: ``M u = Wv D F / f_ref``.
    """

    def __init__(self, cfg: ta.ThrusterConfig) -> None:
        self.cfg = cfg
        self.f_ref = float(cfg.f_max.max())
        self.row = wrench_weights(cfg) / self.f_ref
        self.M = self.row[:, None] * cfg.D * cfg.f_max
        self.lo = cfg.f_min / cfg.f_max
        self.hi = np.ones(cfg.n)
        # a demand whose weighted L1 size is beyond this is out of reach outright
        self.reach_l1 = float(np.abs(self.M).sum(axis=0) @ np.maximum(abs(self.lo), 1.0))
        self.scale = wrench_scale(cfg)
        self.reach_inf = float((np.abs(cfg.D) @ cfg.f_max).max())

    def scaled(self, wrench: np.ndarray) -> np.ndarray:
        return self.row * wrench

    def min_l1_error(self, wrench: np.ndarray) -> float:
        """Least weighted L1 error ``|M u - b|_1`` over the box (inf if plainly beyond)."""
        b = self.scaled(wrench)
        if not np.all(np.isfinite(b)) or np.abs(b).sum() > 4 * self.reach_l1:
            return math.inf
        n = self.cfg.n
        A = np.hstack([self.M, -np.eye(6), np.eye(6)])
        c = np.concatenate([np.zeros(n), np.ones(12)])
        bounds = [(lo, 1.0) for lo in self.lo] + [(0, None)] * 12
        res = linprog(c, A_eq=A, b_eq=b, bounds=bounds, method="highs", options=TIGHT)
        assert res.status == 0, f"reference L1 LP: {res.message}"
        return float(res.fun)

    def min_inf_error(self, wrench: np.ndarray) -> float:
        """Least ``max_j |(D F - C)_j|`` over the box, relative to the wrench scale."""
        if not np.all(np.isfinite(wrench)) or np.abs(wrench).max() > 4 * self.reach_inf:
            return math.inf
        n, S = self.cfg.n, self.scale
        Ds = self.cfg.D * self.cfg.f_max / S
        b = wrench / S
        # variables [u, e]: -e <= Ds u - b <= e
        A_ub = np.block([[Ds, -np.ones((6, 1))], [-Ds, -np.ones((6, 1))]])
        b_ub = np.concatenate([b, -b])
        c = np.zeros(n + 1)
        c[-1] = 1.0
        bounds = [(lo, 1.0) for lo in self.lo] + [(0, None)]
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs", options=TIGHT)
        assert res.status == 0, f"reference L-inf LP: {res.message}"
        return float(res.fun)

    def min_l2_error(self, wrench: np.ndarray) -> float:
        """Least weighted L2 error ``|M u - b|_2`` over the box (bounded least squares)."""
        if not np.all(np.isfinite(wrench)) or np.abs(wrench).max() > 4 * self.reach_inf:
            return math.inf
        res = lsq_linear(self.M, self.scaled(wrench), bounds=(self.lo, self.hi), tol=1e-12)
        return float(np.linalg.norm(self.M @ res.x - self.scaled(wrench)))

    def min_fuel(self, wrench: np.ndarray) -> float | None:
        """Least total thrust (N) that makes ``wrench`` exactly, or None if none does."""
        cfg = self.cfg
        res = linprog(
            cfg.f_max / self.f_ref,
            A_eq=self.M,
            b_eq=self.scaled(wrench),
            bounds=list(zip(self.lo, self.hi)),
            method="highs",
            options=TIGHT,
        )
        return None if res.status != 0 else float(res.fun) * self.f_ref

    def boundary_step(self, centre: np.ndarray, direction: np.ndarray) -> float:
        """Largest ``t`` with ``centre + t direction`` attainable (LP on ``[u, t]``)."""
        n = self.cfg.n
        A = np.hstack([self.M, -self.scaled(direction)[:, None]])
        c = np.zeros(n + 1)
        c[-1] = -1.0
        bounds = [(lo, 1.0) for lo in self.lo] + [(0, None)]
        res = linprog(
            c, A_eq=A, b_eq=self.scaled(centre), bounds=bounds, method="highs", options=TIGHT
        )
        assert res.status == 0, f"boundary LP: {res.message}"
        return float(res.x[-1])


# ---------------------------------------------------------------------------- demands
DEMAND_KINDS = (
    "zero",
    "tiny",
    "subnormal",
    "interior",
    "face",
    "boundary",
    "outside",
    "huge",
    "max",
    "mixed",
)
#: Relative positions around the attainable boundary.
BOUNDARY_SCALES = (0.5, 0.999, 1 - 1e-6, 1 - 1e-9, 1.0, 1 + 1e-9, 1 + 1e-6, 1.001, 2.0)
#: Labels of demands so close to the boundary that either verdict can be right.
GRAY = {f"boundary*{s!r}" for s in map(np.float64, (1 - 1e-9, 1.0, 1 + 1e-9))}


def make_demands(
    cfg: ta.ThrusterConfig, ref: Reference, seed: int, kinds: list[str]
) -> list[tuple[str, np.ndarray]]:
    """Demands of the given kinds for ``cfg`` (deterministic in ``seed``)."""
    rng = np.random.default_rng(seed)
    lo, hi = cfg.f_min, cfg.f_max
    centre = cfg.D @ (0.5 * (lo + hi))
    out: list[tuple[str, np.ndarray]] = []
    for kind in kinds:
        d = rng.normal(size=6)
        d /= np.linalg.norm(d)
        if kind == "zero":
            out.append((kind, np.zeros(6)))
        elif kind == "tiny":
            out.append((kind, cfg.D @ rng.uniform(lo, hi) * 1e-300))
        elif kind == "subnormal":
            w = np.zeros(6)
            w[rng.integers(6)] = 5e-324 * rng.choice([-1, 1])
            out.append((kind, w))
        elif kind == "interior":
            out.append((kind, cfg.D @ rng.uniform(lo, hi)))
        elif kind == "face":
            f = np.where(rng.random(cfg.n) < 0.5, lo, hi)
            keep = rng.random(cfg.n) < 0.2  # a few strictly inside
            f[keep] = rng.uniform(lo, hi)[keep]
            out.append((kind, cfg.D @ f))
        elif kind == "boundary":
            t = ref.boundary_step(centre, d)
            for s in rng.choice(BOUNDARY_SCALES, size=3, replace=False):
                out.append((f"boundary*{s!r}", centre + s * t * d))
        elif kind == "outside":
            t = ref.boundary_step(centre, d)
            t = max(t, 0.1 * ref.reach_inf)  # t = 0: d is outside the range of D
            out.append((kind, centre + t * rng.uniform(1.5, 100) * d))
        elif kind == "huge":
            out.append((kind, d * 10.0 ** rng.uniform(10, 308)))
        elif kind == "max":
            out.append((kind, rng.choice([-1.0, 1.0], size=6) * 1.7e308))
        elif kind == "mixed":
            w = rng.normal(size=6) * 10.0 ** rng.uniform(-300, 300, size=6)
            out.append((kind, w))
    return out


demand_kinds = st.lists(st.sampled_from(DEMAND_KINDS), min_size=4, max_size=10).map(
    lambda ks: [*ks, "boundary", "face", "huge"]
)


# ---------------------------------------------------------------------------- checks
VALID = (ta.Status.OPTIMAL, ta.Status.SATURATED)


def weighted_error(ref: Reference, a: ta.Allocation, order: float) -> float:
    """Weighted, scaled wrench error of an answer (``f_ref`` units)."""
    r = ref.M @ (a.thrusts / ref.cfg.f_max) - ref.scaled(a.requested)
    return float(np.linalg.norm(r, order))


def within_limits(cfg: ta.ThrusterConfig, thrusts: np.ndarray) -> bool:
    slack = ta.LIMIT_RTOL * cfg.f_max
    return bool(np.all(thrusts >= cfg.f_min - slack) and np.all(thrusts <= cfg.f_max + slack))


def optimal_error(ref: Reference, name: str, alloc: ta.Allocator, a: ta.Allocation) -> float:
    """The answer's wrench error, relative to the bound of ``optimal`` (1 = on the bound)."""
    if name == "qp":
        return weighted_error(ref, a, 2) / alloc.residual_tol
    with np.errstate(all="ignore"):
        err = np.abs(ref.cfg.D @ a.thrusts - a.requested).max()
    return float(err) / (WRENCH_RTOL * ref.scale)


def check_answer(
    ref: Reference, name: str, alloc: ta.Allocator, a: ta.Allocation, label: str
) -> None:
    """Assert every property of one answer; ``label`` names the demand in messages."""
    with np.errstate(over="ignore", invalid="ignore"):  # huge demands, in the references
        _check_answer(ref, name, alloc, a, label)


def _check_answer(
    ref: Reference, name: str, alloc: ta.Allocator, a: ta.Allocation, label: str
) -> None:
    cfg = ref.cfg
    why = f"{name} on {label} demand {a.requested.tolist()}: {a.status} {a.message!r}"
    assert a.thrusts.shape == (cfg.n,), why
    if name in ("lp", "qp"):
        assert a.status in VALID, why
    if a.status in VALID:
        assert np.all(np.isfinite(a.thrusts)), f"{why}: non-finite thrusts {a.thrusts}"
        assert within_limits(cfg, a.thrusts), f"{why}: thrusts outside limits {a.thrusts}"
    if a.status is ta.Status.OUT_OF_LIMITS:
        assert not within_limits(cfg, a.thrusts) or not np.all(np.isfinite(a.thrusts)), (
            f"{why}: out_of_limits but every thrust is within limits"
        )
    if a.status is ta.Status.OPTIMAL:
        rel = optimal_error(ref, name, alloc, a)
        assert rel <= 1, f"{why}: optimal with wrench error {rel:.3g} times its bound"
    if a.status is ta.Status.SATURATED:
        own = optimal_error(ref, name, alloc, a)
        exact = ref.min_inf_error(a.requested) / WRENCH_RTOL
        # a lie: the independent LP meets the demand (to 5 % of lp's bound, i.e. to
        # round-off), yet the allocator calls it out of reach; within 1e-9 of the
        # boundary either verdict can be right. onoff's reach is that of its valve
        # patterns, smaller than the LP's (brute force checks it: test_onoff.py)
        assert exact > 0.05 or label in GRAY or name == "onoff", (
            f"{why}: saturated with error {own:.3g} times the bound of optimal, but the "
            f"demand is in reach (error {exact:.3g} times lp's bound)"
        )
        # beyond HUGE_FACTOR x the rated reach a demand is answered for its direction
        # at that size (documented), so lp's least-L1 promise holds below it
        capped = np.abs(a.requested).max() > HUGE_FACTOR * ref.reach_inf
        e_star = math.inf if capped else ref.min_l1_error(a.requested)
        if name == "lp" and math.isfinite(e_star):
            err = weighted_error(ref, a, 1)
            assert err <= e_star * (1 + LP_RTOL) + L1_ATOL, (
                f"{why}: L1 error {err:.9g} above the least attainable {e_star:.9g}"
            )
        if name == "qp" and math.isfinite(e_star):
            e2 = ref.min_l2_error(a.requested)
            err = weighted_error(ref, a, 2)
            # |r|^2 + eps |u|^2 is minimal: |r|^2 <= |r*|^2 + eps * n (u within [0, 1])
            assert err**2 <= e2**2 * (1 + LP_RTOL) + alloc.eps * cfg.n + 1e-12, (
                f"{why}: L2 error {err:.9g} above the least attainable {e2:.9g} + eps"
            )
    if name == "lp" and a.status in VALID:
        made = cfg.D @ np.clip(a.thrusts, cfg.f_min, cfg.f_max)
        best = ref.min_fuel(made)
        if best is not None:
            assert a.fuel <= best * (1 + LP_RTOL) + 1e-8 * cfg.f_max.sum(), (
                f"{why}: fuel {a.fuel:.12g} N above the least {best:.12g} N for its wrench"
            )


def build(name: str, cfg: ta.ThrusterConfig, backend: str | None) -> ta.Allocator:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pinv warns on rank < 6 layouts
        if backend is None:
            return ta.allocator(name, cfg)
        return ta.allocator(name, cfg, backend=backend)


def run_case(name: str, backend: str | None, spec: LayoutSpec, kinds: list[str]) -> None:
    cfg = build_layout(spec)
    ref = Reference(cfg)
    alloc = build(name, cfg, backend)
    for label, w in make_demands(cfg, ref, spec.seed + 1, kinds):
        check_answer(ref, name, alloc, alloc.allocate(w), label)
    if name in ("lp", "qp"):
        check_huge_direction(ref, name, alloc, spec.seed + 2)


def check_huge_direction(ref: Reference, name: str, alloc: ta.Allocator, seed: int) -> None:
    """A huge demand gets the saturated answer of its direction.

    The direction has no small component, so beyond ``4 * reach`` every attainable
    wrench lies on one side of the demand in each component: lp's L1 problem (and so
    its least fuel) no longer depends on the size; qp's answer maximises the weighted
    wrench along the direction (its support point).
    """
    cfg = ref.cfg
    rng = np.random.default_rng(seed)
    d = rng.choice([-1.0, 1.0], 6) * rng.uniform(0.2, 1.0, 6)
    d /= np.abs(d).max()  # largest component 1, smallest 0.2
    far = alloc.allocate(d * (20 * ref.reach_inf))
    m = ref.M.T @ (ref.row * d)  # d . Wv^2 D F / f_ref per unit u
    support = float(np.maximum(m * ref.lo, m * ref.hi).sum())
    for scale in (1e30, 1e200, 1.7e308):
        huge = alloc.allocate(d * scale)  # finite: |d| <= 1
        why = f"{name}: demand {scale:.3g} x {d.tolist()}: {huge.status} {huge.message!r}"
        assert huge.status is ta.Status.SATURATED, why
        assert far.status is ta.Status.SATURATED, f"{why}; far demand: {far.status}"
        if name == "lp":
            assert huge.fuel == pytest.approx(far.fuel, rel=1e-5, abs=1e-9 * cfg.f_max.sum()), why
        else:
            along = float(m @ (huge.thrusts / cfg.f_max))
            assert along >= support - 1e-3 * np.abs(m).sum(), (
                f"{why}: wrench along the demand {along:.9g}, the most attainable {support:.9g}"
            )


# ---------------------------------------------------------------------------- the tests
def _cases() -> list[tuple[str, str | None, int]]:
    """Every allocator on every exact backend (conftest), fewer examples on cvxpy's."""
    return [
        (name, b, SLOW_EXAMPLES if b is not None and b.startswith("cvxpy:") else EXAMPLES)
        for name, b in exact_cases()
    ]


@pytest.mark.parametrize(
    ("name", "backend", "examples"),
    _cases(),
    ids=[f"{n}-{b or 'closed-form'}" for n, b, _ in _cases()],
)
def test_answers_keep_their_promises(name: str, backend: str | None, examples: int) -> None:
    @settings(PROFILE, max_examples=examples)
    @given(spec=layout_specs, kinds=demand_kinds)
    def prop(spec: LayoutSpec, kinds: list[str]) -> None:
        run_case(name, backend, spec, kinds)

    prop()


def test_the_layout_strategy_covers_every_kind() -> None:
    """The generated layouts include non-spanning ones and ones with f_min > 0."""
    spanning = {}
    for kind in ("random", "pairs", "halfspace", "planar"):
        spec = LayoutSpec(7, 14, kind, 0.0, True, 0.3, 0.0)
        cfg = build_layout(spec)
        spanning[kind] = ta.positive_span(cfg)
        assert np.any(cfg.f_min > 0)
    assert spanning["pairs"] and not spanning["halfspace"] and not spanning["planar"]


def test_the_checks_catch_a_lie(paper16: ta.ThrusterConfig) -> None:
    """The property checks reject a forged answer: saturated although exact, out of bounds."""
    ref = Reference(paper16)
    alloc = ta.allocator("lp", paper16)
    good = alloc.allocate([0, 0, 0, 0.01, 0, 0])
    assert good.status is ta.Status.OPTIMAL
    check_answer(ref, "lp", alloc, good, "interior")
    forged = ta.Allocation(good.thrusts, good.requested, ta.Status.SATURATED, "lp", paper16)
    with pytest.raises(AssertionError, match="demand is in reach"):
        check_answer(ref, "lp", alloc, forged, "interior")
    over = ta.Allocation(good.thrusts * 100, good.requested, ta.Status.OPTIMAL, "lp", paper16)
    with pytest.raises(AssertionError, match="outside limits"):
        check_answer(ref, "lp", alloc, over, "interior")
    wasteful = ta.Allocation(good.thrusts + 0.01, good.requested, ta.Status.OPTIMAL, "lp", paper16)
    with pytest.raises(AssertionError, match="fuel"):
        check_answer(ref, "lp", alloc, wasteful, "interior")

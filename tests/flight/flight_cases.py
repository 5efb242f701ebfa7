"""Shared by the flight tests: the compiler skip, the layouts, demand and limit draws."""

from __future__ import annotations

import os

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.allocation import limit_violations
from thrustalloc.allocators.verdict import WRENCH_RTOL, wrench_scale
from thrustalloc.flight import find_compiler
from thrustalloc.spanning import positive_span_lp

LONG = os.environ.get("THRUSTALLOC_LONG", "") not in ("", "0")
#: Demands per layout in the agreement tests.
ROWS = 10_000 if LONG else 1_000
#: Calls of each fuzz run under the sanitizers.
FUZZ_CALLS = 1_000_000 if LONG else 10_000

CC = find_compiler()
needs_cc = pytest.mark.skipif(
    CC is None,
    reason="no C compiler found ($CC, cc, gcc or clang on PATH): the flight code is C "
    "compiled on this machine",
)


def controllable_layout(n: int, seed: int, f_min_every: int = 0) -> ta.ThrusterConfig:
    """A random layout of ``n`` thrusters (f_max 0.5-2 N) that positively spans R^6."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        f_max = rng.uniform(0.5, 2.0, n)
        f_min = np.zeros(n)
        if f_min_every:
            f_min[::f_min_every] = 0.02 * f_max[::f_min_every]
        cfg = ta.ThrusterConfig(
            names=tuple(f"R{i}" for i in range(n)),
            positions=rng.uniform(-1, 1, size=(n, 3)),
            directions=dirs,
            f_max=f_max,
            f_min=f_min,
        )
        if positive_span_lp(cfg):
            return cfg
    raise RuntimeError(f"no controllable random layout of {n} thrusters")


def layout(name: str) -> ta.ThrusterConfig:
    """``paper16``, ``random28`` (some f_min > 0) or ``random64``."""
    if name == "paper16":
        return ta.load_config("paper16")
    if name == "random28":
        return controllable_layout(28, 28, f_min_every=4)
    return controllable_layout(64, 64)


LAYOUTS = ("paper16", "random28", "random64")


def reach(cfg: ta.ThrusterConfig, f_min: np.ndarray, f_max: np.ndarray) -> float:
    """Largest wrench component the limits can make."""
    D = cfg.D
    return float(np.maximum(np.abs(D * f_max), np.abs(D * f_min)).sum(axis=1).max())


def demands(
    cfg: ta.ThrusterConfig, k: int, rng: np.random.Generator, f_min=None, f_max=None
) -> tuple[np.ndarray, list[str]]:
    """``k`` demands of every kind, for the limits ``f_min``, ``f_max`` (default the layout's)."""
    lo = cfg.f_min if f_min is None else np.asarray(f_min)
    hi = cfg.f_max if f_max is None else np.asarray(f_max)
    size = reach(cfg, lo, hi)
    huge = 10.0 * float((np.abs(cfg.D) @ cfg.f_max).max())
    kinds = rng.choice(
        ["attainable", "out_of_reach", "direction", "huge", "zero", "vertex"],
        size=k,
        p=[0.45, 0.25, 0.1, 0.08, 0.06, 0.06],
    )
    W = np.empty((k, 6))
    for i, kind in enumerate(kinds):
        F = lo + rng.uniform(0, 1, cfg.n) * (hi - lo)
        w = cfg.D @ F
        if kind == "out_of_reach":
            w = w * rng.uniform(1.5, 8.0)
        elif kind == "direction":
            w = rng.uniform(-1, 1, 6) * size * rng.uniform(0.1, 2.0)
        elif kind == "huge":
            w = rng.uniform(-1, 1, 6) * huge * 10.0 ** rng.uniform(0.1, 12)
        elif kind == "zero":
            w = np.zeros(6)
        elif kind == "vertex":
            j = rng.integers(cfg.n)
            w = cfg.D[:, j] * hi[j]
        W[i] = w
    return W, list(kinds)


def random_limits(cfg: ta.ThrusterConfig, rng: np.random.Generator):
    """Per-cycle limits: some thrusters failed off or kept out, stuck on, or in a band."""
    lo, hi = np.zeros(cfg.n), np.array(cfg.f_max)
    for j in rng.choice(cfg.n, size=rng.integers(1, max(2, cfg.n // 6)), replace=False):
        kind = rng.integers(3)
        if kind == 0:
            lo[j] = hi[j] = 0.0
        elif kind == 1:
            lo[j] = hi[j] = rng.uniform(0.05, 0.9) * cfg.f_max[j]
        else:
            a, b = np.sort(rng.uniform(0, 1, 2)) * cfg.f_max[j]
            lo[j], hi[j] = a, b
    return lo, hi


def answer_problems(cfg, a, f_min, f_max) -> list[str]:
    """What is wrong with one flight answer on its own (empty when nothing)."""
    out = []
    status = a.status.value
    if status == "failed":
        if not np.array_equal(a.thrusts, f_min):
            out.append("failed, but the command is not f_min")
        return out
    why = limit_violations(cfg, a.thrusts, f_min, f_max)
    if why:
        out.append(why)
    tol = WRENCH_RTOL * wrench_scale(cfg)
    if status == "optimal" and np.abs(a.residual).max() > tol:
        out.append(f"optimal but the wrench misses by {np.abs(a.residual).max():.3g} > {tol:.3g}")
    return out


def compare(fa, lp, W, kinds=None, limits=None, every: int = 25) -> tuple[list[str], int]:
    """Allocate every row with both; each mismatch as a line. ``limits(i)`` every ``every`` rows.

    Returns the mismatches and the number of rows whose thrusts are the library's vertex
    (every thrust within 1e-9 of the largest rated thrust: the same vertex, computed
    along another path of pivots). With a rate limit, a row whose thrusts differ in any
    bit (round-off, or another vertex at equal fuel: the library's HiGHS fallback does
    not break ties as the simplex does) hands the library's command to the C code as
    its previous one, so the next windows are the same.
    """
    cfg = fa.config
    floor = 1e-15 * float(cfg.f_max.sum())
    problems, same_vertex = [], 0
    vertex_tol = 1e-9 * float(cfg.f_max.max())
    for i, w in enumerate(W):
        if limits is not None and i % every == 0:
            lo, hi = limits(i)
            fa.set_limits(lo, hi)
            lp.set_limits(lo, hi)
        a, b = fa.allocate(w), lp.allocate(w)
        kind = kinds[i] if kinds is not None else "?"
        where = f"row {i} ({kind})"
        if a.status is not b.status:
            problems.append(f"{where}: C {a.status.value}, library {b.status.value}: {b.message}")
            continue
        same = bool(np.array_equal(a.thrusts, b.thrusts))
        same_vertex += bool(np.abs(a.thrusts - b.thrusts).max() <= vertex_tol)
        if not same and fa.options["max_rate"] is not None and b.valid:
            fa.set_previous(b.thrusts)
        if a.valid and abs(a.fuel - b.fuel) > max(1e-12 * abs(b.fuel), floor):
            problems.append(f"{where}: fuel C {a.fuel!r}, library {b.fuel!r}")
        problems += [f"{where}: {p}" for p in answer_problems(cfg, a, fa.f_min, fa.f_max)]
    return problems, same_vertex

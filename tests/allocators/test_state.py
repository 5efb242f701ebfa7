"""State that must not leak: history, buffers, copies and threads, on awkward layouts.

Every allocator on every exact backend, on layouts with ``f_min > 0`` and layouts that
do not positively span, after a history of demands in and out of reach, huge ones and
refused ones: each answer equals a fresh allocator's; a returned ``Allocation`` never
changes afterwards, and neither does it follow the caller's input array; a pickled or
deep-copied allocator in mid-run answers as a fresh one; four threads sharing one
allocator answer as the serial run. Answers are compared as in
``benchmarks/soak.py``: same status, lp and onoff fuel to 1e-9 relative, other thrusts to 1e-6
``f_max``.
"""

from __future__ import annotations

import copy
import pickle
import threading
import warnings

import numpy as np
import pytest
from conftest import exact_cases

import thrustalloc as ta


def _layout(seed: int, n: int, halfspace: bool, f_min_frac: float) -> ta.ThrusterConfig:
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n, 3))
    if halfspace:  # nothing pushes along -z: not positively spanning
        dirs[:, 2] = np.abs(dirs[:, 2]) + 0.05
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    f_max = rng.uniform(0.5, 2.0, n) * 10.0 ** rng.uniform(-2, 2)
    f_min = np.where(rng.random(n) < 0.5, f_min_frac * f_max, 0.0)
    return ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(n)),
        positions=rng.uniform(-1, 1, size=(n, 3)),
        directions=dirs,
        f_max=f_max,
        f_min=f_min,
    )


LAYOUTS = {
    "fmin12": _layout(21, 12, False, 0.3),
    "halfspace9": _layout(22, 9, True, 0.0),
}


CASES = exact_cases()  # every allocator on every exact backend of its kind
IDS = [f"{n}-{b or 'closed-form'}" for n, b in CASES]


def build(name: str, cfg: ta.ThrusterConfig, backend: str | None) -> ta.Allocator:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pinv: rank or spanning warnings
        return ta.allocator(name, cfg, **({} if backend is None else {"backend": backend}))


def history(cfg: ta.ThrusterConfig, count: int, seed: int) -> list[object]:
    """Demands in reach, out of reach, huge and invalid, shuffled."""
    rng = np.random.default_rng(seed)
    reach = float((np.abs(cfg.D) @ cfg.f_max).max())
    out: list[object] = []
    for k in range(count):
        f = rng.uniform(cfg.f_min, cfg.f_max)
        kind = k % 6
        if kind in (0, 1):
            out.append(cfg.D @ f)
        elif kind == 2:
            out.append(cfg.D @ f * rng.uniform(1.5, 4))
        elif kind == 3:
            out.append(rng.normal(size=6) * reach * 10.0 ** rng.uniform(0, 300))
        elif kind == 4:
            out.append(np.where(rng.random(6) < 0.5, -1.7e308, 1.7e308))
        else:
            out.append([np.nan, "x", None, b"", [1, 2], 1 + 1j][k // 6 % 6])
    return out


def same(alloc: ta.Allocator, a: ta.Allocation, b: ta.Allocation) -> bool:
    if a.status is not b.status:
        return False
    # lp and onoff answers tie (equal fuel, other thrusters): their fuel is the answer
    if alloc.name in ("lp", "onoff") and a.status is not ta.Status.FAILED:
        floor = 1e-12 * float(alloc.config.f_max.sum())  # fuels of round-off size
        return abs(a.fuel - b.fuel) <= 1e-9 * max(abs(a.fuel), abs(b.fuel)) + floor
    return bool(np.allclose(a.thrusts, b.thrusts, rtol=0, atol=1e-6 * alloc.config.f_max.max()))


def answer(alloc: ta.Allocator, w: object) -> ta.Allocation | None:
    try:
        return alloc.allocate(w)
    except ta.DemandError:
        return None


def probes(cfg: ta.ThrusterConfig) -> list[np.ndarray]:
    rng = np.random.default_rng(99)
    return [cfg.D @ rng.uniform(cfg.f_min, cfg.f_max) * s for s in (0.3, 1.0, 1.0, 2.5, 1e250)]


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize(("name", "backend"), CASES, ids=IDS)
def test_answers_do_not_depend_on_history(name: str, backend: str | None, layout: str) -> None:
    cfg = LAYOUTS[layout]
    used = build(name, cfg, backend)
    slow = (backend or "").startswith("cvxpy:")
    demands = history(cfg, 24 if slow else 120, seed=5)
    answers = [answer(used, w) for w in demands]
    fresh = build(name, cfg, backend)
    for w, a in zip(demands, answers):
        if a is None:
            assert answer(fresh, w) is None, f"{name}: {w!r} refused only after a history"
            continue
        b = fresh.allocate(w)
        assert same(used, a, b), (
            f"{name}/{backend} on {layout}, demand {np.asarray(w).tolist()}: after a history "
            f"{a.status} fuel {a.fuel:.12g}, fresh {b.status} fuel {b.fuel:.12g}"
        )


@pytest.mark.parametrize(("name", "backend"), CASES, ids=IDS)
def test_a_returned_allocation_never_changes(name: str, backend: str | None) -> None:
    cfg = LAYOUTS["fmin12"]
    alloc = build(name, cfg, backend)
    w = np.array(probes(cfg)[1])
    first = alloc.allocate(w)
    kept = (first.thrusts.copy(), first.requested.copy(), first.achieved.copy(), first.status)
    w[:] = 1e3  # the caller reuses its input buffer
    for other in history(cfg, 12, seed=6):
        answer(alloc, other)
    assert np.array_equal(first.thrusts, kept[0], equal_nan=True)
    assert np.array_equal(first.requested, kept[1])
    assert np.array_equal(first.achieved, kept[2], equal_nan=True)
    assert first.status is kept[3]
    assert not first.thrusts.flags.writeable and not first.requested.flags.writeable


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize(("name", "backend"), CASES, ids=IDS)
def test_a_copy_made_mid_run_answers_as_a_fresh_allocator(
    name: str, backend: str | None, how: str
) -> None:
    cfg = LAYOUTS["halfspace9"]
    alloc = build(name, cfg, backend)
    for w in history(cfg, 18, seed=7):
        answer(alloc, w)
    twin = pickle.loads(pickle.dumps(alloc)) if how == "pickle" else copy.deepcopy(alloc)
    fresh = build(name, cfg, backend)
    assert twin.options == fresh.options
    for w in probes(cfg):
        a, b = twin.allocate(w), fresh.allocate(w)
        assert same(fresh, a, b), f"{how} of {name}: {a.status} vs fresh {b.status}"
        assert same(fresh, alloc.allocate(w), b)  # the original is unharmed


def test_a_failed_layout_allocator_stays_bounded_and_copies() -> None:
    cfg = LAYOUTS["fmin12"]
    stuck = {"R1": float(cfg.f_max[1]), "R4": float(cfg.f_min[4])}
    for name in ("lp", "qp"):
        alloc = ta.failed_allocator(name, cfg, failed=["R0", "R7"], stuck=stuck)
        twin = pickle.loads(pickle.dumps(alloc))
        for w in history(cfg, 30, seed=8):
            a = answer(alloc, w)
            if a is None:
                continue
            assert a.status in (ta.Status.OPTIMAL, ta.Status.SATURATED), (name, w, a.message)
            assert np.all(np.isfinite(a.thrusts))
            assert a.thrusts[0] == a.thrusts[7] == 0.0
            assert a.thrusts[1] == stuck["R1"] and a.thrusts[4] == stuck["R4"]
            slack = ta.LIMIT_RTOL * cfg.f_max
            working = [i for i in range(cfg.n) if i not in (0, 1, 4, 7)]
            assert np.all(a.thrusts[working] >= cfg.f_min[working] - slack[working])
            assert np.all(a.thrusts[working] <= cfg.f_max[working] + slack[working])
            b = twin.allocate(w)
            assert b.status is a.status


THREADED = [
    (n, b)
    for n, b in CASES
    if not (b or "").startswith("cvxpy:")  # milliseconds per call: covered serially
]


def run_threads(
    shared: ta.Allocator, demands: list[np.ndarray], threads: int = 4
) -> tuple[list[ta.Allocation | None], list[BaseException]]:
    """Allocate ``demands`` from ``threads`` threads at once, interleaved."""
    got: list[ta.Allocation | None] = [None] * len(demands)
    errors: list[BaseException] = []
    start = threading.Barrier(threads)

    def work(first: int) -> None:
        start.wait()
        for i in range(first, len(demands), threads):
            try:
                got[i] = shared.allocate(demands[i])
            except BaseException as exc:  # reported by the caller
                errors.append(exc)

    pool = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    return got, errors


@pytest.mark.parametrize(("name", "backend"), THREADED, ids=[f"{n}-{b}" for n, b in THREADED])
def test_four_threads_on_awkward_layouts_give_the_serial_answers(
    name: str, backend: str | None
) -> None:
    for layout, cfg in LAYOUTS.items():
        demands = [w for w in history(cfg, 240, seed=9) if isinstance(w, np.ndarray)]
        reference = build(name, cfg, backend)
        serial = [reference.allocate(w) for w in demands]
        shared = build(name, cfg, backend)
        got, errors = run_threads(shared, demands)
        assert not errors, errors[:3]
        bad = [
            i for i, (s, g) in enumerate(zip(serial, got)) if g is None or not same(shared, s, g)
        ]
        assert not bad, (
            f"{name}/{backend} on {layout}: {len(bad)} of {len(demands)} threaded answers "
            f"differ from the serial run, e.g. #{bad[0]}"
        )

"""allocate_batch: the same answers as allocate() row by row, as one object of arrays."""

from __future__ import annotations

import pickle
import threading

import numpy as np
import pytest
from conftest import random_layout

import thrustalloc as ta
from thrustalloc.allocators.batch import AllocationBatch

NAMES = ["lp", "qp", "pinv", "nullspace"]


def demands(cfg: ta.ThrusterConfig, k: int, seed: int = 0, huge: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    W = (cfg.D @ (rng.uniform(0, 0.6, (cfg.n, k)) * cfg.f_max[:, None])).T
    W[rng.random(k) < 0.2] *= 6.0  # out of reach
    W[rng.random(k) < 0.05] = 0.0  # zero demands
    if huge:
        W[3] = [1e12, 0, 0, 0, 0, -1e12]
    return W


def one_by_one(alloc: ta.allocators.Allocator, W: np.ndarray) -> list[ta.Allocation]:
    return [alloc.allocate(w) for w in W]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("layout", ["paper16", "random10", "random24"])
def test_batch_equals_allocate_row_by_row(name, layout):
    if layout == "paper16":
        cfg = ta.load_config("paper16")
    else:
        n = int(layout[6:])
        cfg = random_layout(np.random.default_rng(n), n, f_max=0.3)
    W = demands(cfg, 400, huge=True)
    batch = ta.allocator(name, cfg).allocate_batch(W)
    ref = one_by_one(ta.allocator(name, cfg), W)
    assert isinstance(batch, AllocationBatch) and len(batch) == len(W)
    assert list(batch.status) == [a.status.value for a in ref]
    T = np.array([a.thrusts for a in ref])
    scale = float(cfg.f_max.max())
    tol = 1e-8 if name == "qp" else 1e-12
    if name == "lp":
        # the same kernel runs the rows in the same order from the same warm start
        # (the huge row is answered again by the per-call path, from a later start)
        plain = np.arange(len(W)) != 3
        np.testing.assert_array_equal(batch.thrusts[plain], T[plain])
        np.testing.assert_allclose(batch.thrusts, T, rtol=0, atol=1e-9 * scale)
    else:  # vectorised arithmetic: equal to round-off (qp's conditioning amplifies it)
        np.testing.assert_allclose(batch.thrusts, T, rtol=0, atol=tol * scale)
    np.testing.assert_allclose(
        batch.fuel, [a.fuel for a in ref], rtol=1e-9, atol=cfg.n * tol * scale
    )
    big = 1e-12 * np.abs(W).max(axis=1, keepdims=True)  # round-off of the huge row
    ach = np.array([a.achieved for a in ref])
    res = np.array([a.residual for a in ref])
    assert np.all(np.abs(batch.achieved - ach) <= 1e-9 * scale + big)
    assert np.all(np.abs(batch.residual - res) <= 1e-9 * scale + big)
    if name != "qp":  # qp's active set can flip on a thrust at 1e-6 f_max by round-off
        for i in range(len(W)):
            assert tuple(np.flatnonzero(batch.active[i])) == ref[i].active
            assert batch.message(i) == ref[i].message
    if name in ("lp", "qp"):
        assert batch.counts()["optimal"] > 0 and batch.counts()["saturated"] > 0


def test_batch_rows_are_allocations_and_cdop_matches():
    cfg = ta.load_config("paper16")
    W = demands(cfg, 60, seed=3)
    batch = ta.allocator("lp", cfg).allocate_batch(W)
    ref = one_by_one(ta.allocator("lp", cfg), W)
    for i in range(len(W)):
        row = batch[i]
        assert isinstance(row, ta.Allocation)
        assert row.status is ref[i].status and row.message == ref[i].message
        np.testing.assert_array_equal(row.thrusts, ref[i].thrusts)
        if np.isfinite(ref[i].cdop):
            assert batch.cdop[i] == pytest.approx(ref[i].cdop, rel=1e-12)
        else:
            assert not np.isfinite(batch.cdop[i])
    assert batch[-1].status is ref[-1].status
    with pytest.raises(IndexError, match="out of range"):
        batch[len(W)]


def test_batch_arrays_are_read_only_and_batches_pickle():
    cfg = ta.load_config("paper16")
    batch = ta.allocator("qp", cfg).allocate_batch(demands(cfg, 50))
    for attr in (
        "thrusts",
        "requested",
        "status",
        "codes",
        "achieved",
        "residual",
        "fuel",
        "active",
        "cdop",
        "iterations",
        "valid",
    ):
        arr = getattr(batch, attr)
        assert not arr.flags.writeable, attr
        with pytest.raises(ValueError, match="assignment destination is read-only"):
            arr[0] = arr[0]
    again = pickle.loads(pickle.dumps(batch))
    np.testing.assert_array_equal(again.thrusts, batch.thrusts)
    assert list(again.status) == list(batch.status)
    assert not again.thrusts.flags.writeable
    assert [again.message(i) for i in range(50)] == [batch.message(i) for i in range(50)]
    assert batch.valid.sum() == batch.counts()["optimal"] + batch.counts()["saturated"]


@pytest.mark.parametrize("name", ["qp", "nullspace", "onoff"])
def test_batch_attributes_cannot_be_reassigned_or_deleted(name):
    cfg = ta.load_config("paper16")
    W = demands(cfg, 4)
    batch = ta.allocator(name, cfg).allocate_batch(W)
    fuel, codes = batch.fuel.copy(), batch.codes.copy()
    again = pickle.loads(pickle.dumps(batch))
    for b in (batch, again):
        for attr in ("thrusts", "requested", "codes", "f_min", "f_max", "allocator", "fuel"):
            with pytest.raises(AttributeError, match=f"{attr} cannot be set"):
                setattr(b, attr, getattr(b, attr) * 2)
            with pytest.raises(AttributeError, match=f"{attr} cannot be deleted"):
                delattr(b, attr)
        with pytest.raises(AttributeError, match="cannot be set"):
            b.new_field = 1  # type: ignore[attr-defined]
        with pytest.raises(ValueError, match="read-only"):
            b.f_max[0] = 1.0
        np.testing.assert_array_equal(b.fuel, fuel)  # the answers it reports are unchanged
        np.testing.assert_array_equal(b.codes, codes)
        np.testing.assert_allclose(b.fuel, b.thrusts.sum(axis=1), rtol=0, atol=1e-15)
    if name == "onoff":
        with pytest.raises(AttributeError, match="on_times cannot be set"):
            batch.on_times = batch.on_times * 0  # type: ignore[misc]


@pytest.mark.parametrize(
    "bad, what",
    [
        (np.zeros((3, 5)), "shape"),
        (np.zeros(6), "shape"),
        (np.ones((2, 6), dtype=bool), "booleans"),
        (np.array([["1"] * 6]), "strings"),
        (np.ones((2, 6), dtype=complex), "complex"),
        ([[0, 0, 0, 0, 0, 0], [0, 0, 0]], "row 2"),
        ([[0] * 6, [True] * 6], "row 2.*boolean"),
        ("abcdef", "str"),
    ],
)
def test_bad_batches_are_refused_with_one_clear_error(bad, what):
    alloc = ta.allocator("lp", ta.load_config("paper16"))
    with pytest.raises(ta.errors.DemandError, match=what):
        alloc.allocate_batch(bad)


def test_a_non_finite_row_is_named():
    alloc = ta.allocator("pinv", ta.load_config("paper16"))
    W = np.zeros((5, 6))
    W[3, 2] = np.nan
    with pytest.raises(ta.errors.DemandError, match="row 4"):
        alloc.allocate_batch(W)


def test_empty_batch():
    batch = ta.allocator("nullspace", ta.load_config("paper16")).allocate_batch(np.zeros((0, 6)))
    assert len(batch) == 0 and batch.thrusts.shape == (0, 16) and batch.cdop.shape == (0,)


def test_failed_layout_goes_through_the_per_call_path():
    cfg = ta.load_config("paper16").without([0, 1, 2, 3])
    W = demands(ta.load_config("paper16"), 20)
    batch = ta.allocator("nullspace", cfg).allocate_batch(W)
    ref = one_by_one(ta.allocator("nullspace", cfg), W)
    assert list(batch.status) == [a.status.value for a in ref]


def test_threads_share_one_allocator():
    cfg = ta.load_config("paper16")
    alloc = ta.allocator("lp", cfg)
    W = demands(cfg, 300, seed=5)
    ref = ta.allocator("lp", cfg).allocate_batch(W)
    out: list[AllocationBatch] = []

    def work() -> None:
        out.append(alloc.allocate_batch(W))

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for b in out:  # calls are serialised: statuses and fuel are those of any one run
        assert list(b.status) == list(ref.status)
        np.testing.assert_allclose(b.fuel, ref.fuel, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_batch_follows_limits_set_and_held_thrusters(name, paper16):
    """New limits, a thruster off and one stuck: the batch still equals allocate()."""
    W = demands(paper16, 120, seed=5)
    f_max = np.array(paper16.f_max) * np.linspace(0.6, 1.0, paper16.n)
    allocs = [ta.allocator(name, paper16) for _ in range(2)]
    for alloc in allocs:
        alloc.set_limits(f_max=f_max)
    batch = allocs[0].allocate_batch(W)
    ref = one_by_one(allocs[1], W)
    assert list(batch.status) == [a.status.value for a in ref]
    np.testing.assert_allclose(batch.thrusts, [a.thrusts for a in ref], rtol=0, atol=1e-8 * 0.04)
    assert np.all(batch.thrusts[batch.valid] <= f_max * (1 + 1e-9))
    held = ta.failure_limits(paper16, failed=["T3"], stuck={"T7": 0.01})
    for alloc in allocs:
        alloc.set_limits(*held)
    batch = allocs[0].allocate_batch(W)
    ref = one_by_one(allocs[1], W)
    assert list(batch.status) == [a.status.value for a in ref]
    np.testing.assert_array_equal(batch.thrusts[:, 2], 0.0)
    np.testing.assert_array_equal(batch.thrusts[:, 6], 0.01)
    np.testing.assert_allclose(batch.thrusts, [a.thrusts for a in ref], rtol=0, atol=1e-8 * 0.04)


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_batch_with_a_rate_limit_is_the_loop(name, paper16):
    """Each row's rate window comes from the previous row's command, as in a loop."""
    W = demands(paper16, 80, seed=6)
    a, b = (ta.allocator(name, paper16, max_rate=0.05, dt=0.1) for _ in range(2))
    batch = a.allocate_batch(W)
    ref = one_by_one(b, W)
    assert list(batch.status) == [r.status.value for r in ref]
    np.testing.assert_allclose(batch.thrusts, [r.thrusts for r in ref], rtol=0, atol=1e-12)
    both = batch.valid[1:] & batch.valid[:-1]  # the window is the previous valid command's
    assert both.sum() > 10
    steps = np.abs(np.diff(batch.thrusts, axis=0))[both]
    assert steps.max() <= 0.05 * 0.1 + 1e-9 * 0.04


@pytest.mark.parametrize("policy", ["direction", "torque_first"])
@pytest.mark.parametrize("name", ["lp", "qp"])
def test_batch_with_a_saturation_policy(name, policy, paper16):
    W = demands(paper16, 60, seed=7)
    batch = ta.allocator(name, paper16, saturation=policy).allocate_batch(W)
    ref = one_by_one(ta.allocator(name, paper16, saturation=policy), W)
    assert list(batch.status) == [r.status.value for r in ref]
    np.testing.assert_allclose(batch.thrusts, [r.thrusts for r in ref], rtol=0, atol=1e-8 * 0.04)
    assert (batch.status == "saturated").any()


def test_a_batch_row_asks_the_reach_check_afresh(paper16):
    """A row no cheap certificate settles gets the reach check of its own demand, under
    the allocator's lock: no result left by an earlier demand is reused."""
    qp = ta.allocator("qp", paper16)
    inside = paper16.D @ (np.linspace(0.1, 0.9, paper16.n) * paper16.f_max)
    far = np.array([0, 0, 0, 1.0, 0, 0])
    qp._memo = (qp._reach_solve(far),)  # an earlier demand's result: out of reach
    assert qp._memo[0][0] is False
    # zero thrusts for the attainable demand: inside the limits, the demand missed
    first = (np.zeros((1, paper16.n)), np.zeros(1, bool), np.ones(1, bool), np.zeros(1, int))
    rows = qp._solved_rows(inside[None, :], first)
    assert rows.codes.tolist() == [0]  # optimal: the per-call path answered, not saturated
    np.testing.assert_allclose(rows.thrusts[0], qp.allocate(inside).thrusts, atol=1e-12)

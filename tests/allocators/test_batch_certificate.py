"""A saturated batch row carries the certificate allocate() gives: the same bound and gap.

Every row of ``allocate_batch`` is ``allocate()`` on the same demand: on a mix of
attainable demands, demands out of reach and huge ones (10x to 1000x the reach) the
statuses, thrusts, ``error_bound`` and ``error_gap`` of each row equal those of a
loop of ``allocate()`` on a fresh allocator with the same limits, and the bound is
checked against the least error computed independently (scipy's HiGHS linprog for
lp's weighted L1 error). A first backend that answers zeros is not certified: its rows
take the next backend (or ``failed`` with ``f_min``) in the batch as in ``allocate()``.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import random_layout
from test_saturated_certificate import _nearest_l1, _zeros_from_the_chain

import thrustalloc as ta
from thrustalloc.allocators.verdict import Verdict
from thrustalloc.solvers.daqp_ import _DaqpPrepared
from thrustalloc.solvers.dualsimplex_ import ElasticChain

#: The allocators whose allocate() certifies a saturated answer.
CERTIFIED = ["lp", "qp"]


def _layout(name: str) -> ta.ThrusterConfig:
    if name == "paper16":
        return ta.load_config("paper16")
    return random_layout(np.random.default_rng(28), 28, f_max=0.3)


def _mixed_demands(cfg: ta.ThrusterConfig, k: int = 300, seed: int = 1) -> np.ndarray:
    """60 % attainable, 30 % out of reach (3x to 8x), 10 % huge (10x to 1000x the reach)."""
    rng = np.random.default_rng(seed)
    W = (cfg.D @ (rng.uniform(0, 0.6, (cfg.n, k)) * cfg.f_max[:, None])).T
    kind = rng.permutation(np.repeat([0, 1, 2], [k * 6 // 10, k * 3 // 10, k - k * 9 // 10]))
    out = kind == 1
    W[out] *= rng.uniform(3, 8, (out.sum(), 1))
    huge = kind == 2
    reach = Verdict(cfg, cfg.f_min, cfg.f_max).reach
    u = rng.normal(size=(huge.sum(), 6))
    u /= np.abs(u).max(axis=1, keepdims=True)
    W[huge] = u * reach * 10 ** rng.uniform(1, 3, (huge.sum(), 1))
    return W


def _limited(name: str, cfg: ta.ThrusterConfig) -> ta.allocators.Allocator:
    """An allocator with limits of its own: some thrusters capped, one off."""
    alloc = ta.allocator(name, cfg)
    f_max = np.array(cfg.f_max) * np.where(np.arange(cfg.n) % 3 == 0, 0.7, 1.0)
    f_max[1] = 0.0
    alloc.set_limits(f_max=f_max)
    return alloc


def _assert_rows_are_allocate(batch: ta.AllocationBatch, ref: list[ta.Allocation]) -> None:
    assert list(batch.status) == [a.status.value for a in ref]
    np.testing.assert_allclose(batch.thrusts, [a.thrusts for a in ref], rtol=0, atol=1e-12)
    bound = np.array([a.error_bound for a in ref])
    gap = np.array([a.error_gap for a in ref])
    sat = batch.status == "saturated"
    assert np.isnan(batch.error_bound[~sat]).all() and np.isnan(batch.error_gap[~sat]).all()
    assert np.isfinite(batch.error_bound[sat]).all() and np.isfinite(batch.error_gap[sat]).all()
    # round-off of the bound's sums: relative to the size of the demand
    size = np.abs(batch.requested).max(axis=1)
    tol = 1e-12 * (1 + size)
    assert np.all(np.abs(batch.error_bound - bound)[sat] <= tol[sat])
    assert np.all(np.abs(batch.error_gap - gap)[sat] <= tol[sat])
    assert [batch[i].backend for i in range(len(batch))] == [a.backend for a in ref]
    for i in np.flatnonzero(sat):  # an Allocation of the batch carries them too
        assert batch[i].error_bound == batch.error_bound[i]
        assert batch[i].error_gap == batch.error_gap[i]


@pytest.mark.parametrize("name", CERTIFIED)
@pytest.mark.parametrize("layout", ["paper16", "random28"])
def test_batch_certificates_equal_allocate_row_by_row(name, layout):
    cfg = _layout(layout)
    W = _mixed_demands(cfg)
    batch = _limited(name, cfg).allocate_batch(W)
    ref = [_limited(name, cfg).allocate(w) for w in W]
    _assert_rows_are_allocate(batch, ref)
    counts = batch.counts()
    assert counts["optimal"] >= 100 and counts["saturated"] >= 80, counts
    assert counts["failed"] == 0


@pytest.mark.parametrize("layout", ["paper16", "random28"])
def test_lp_batch_bounds_hold_against_an_independent_nearest_error(layout):
    cfg = _layout(layout)
    W = _mixed_demands(cfg, 120, seed=2)
    lp = ta.allocator("lp", cfg)
    batch = lp.allocate_batch(W)
    wv = np.asarray(lp._wv)
    sat = np.flatnonzero(batch.status == "saturated")
    assert len(sat) >= 30
    for i in sat[::4]:
        least = _nearest_l1(cfg, wv, W[i])
        err = float(np.abs(wv * batch.residual[i]).sum())
        # the bound is below the least error and the error its answer's own
        assert batch.error_bound[i] <= least * (1 + 1e-9) + 1e-9
        assert err == pytest.approx(batch.error_bound[i] + batch.error_gap[i], abs=1e-9)
        assert batch.error_gap[i] <= 1e-8 * (err + cfg.f_max.max())


def _zeros_from_the_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled chain's batch loop answers zeros and its checks say nothing, as its
    per-call form does (``_zeros_from_the_chain``)."""
    call_many = ElasticChain.call_many

    def zeros(self: ElasticChain, W: np.ndarray) -> tuple[np.ndarray, ...]:
        thrusts, verdicts, *rest = call_many(self, W)
        return (np.zeros_like(thrusts), np.zeros_like(verdicts), *rest)

    monkeypatch.setattr(ElasticChain, "call_many", zeros)


@pytest.mark.parametrize("fallbacks", [None, ()])
def test_lp_zeros_from_the_first_backend_are_answered_as_allocate(fallbacks, monkeypatch):
    cfg = _layout("paper16")
    W = _mixed_demands(cfg, 90, seed=3)
    _zeros_from_the_chain(monkeypatch)
    _zeros_from_the_batch(monkeypatch)
    lp = ta.allocator("lp", cfg, fallbacks=fallbacks)
    batch = lp.allocate_batch(W)
    ref = [ta.allocator("lp", cfg, fallbacks=fallbacks).allocate(w) for w in W]
    _assert_rows_are_allocate(batch, ref)
    # out of reach, not huge (a huge demand is solved by a path the patch leaves alone)
    size = np.abs(W).max(axis=1)
    far = (batch.status != "optimal") & (size <= lp._huge)
    assert far.sum() >= 15
    if fallbacks is None:  # the next backend's certified answers, never the zeros
        assert (batch.status[far] == "saturated").all()
        assert all(batch[i].backend == "highs" for i in np.flatnonzero(far))
        assert (batch.fuel[far] > 0).all()
    else:  # no other backend: f_min
        assert (batch.status[far] == "failed").all()
        np.testing.assert_array_equal(
            batch.thrusts[far], np.broadcast_to(cfg.f_min, (far.sum(), cfg.n))
        )


def test_qp_zeros_from_daqp_are_answered_as_allocate(monkeypatch):
    cfg = _layout("paper16")
    W = _mixed_demands(cfg, 90, seed=4)
    monkeypatch.setattr(_DaqpPrepared, "solve_x", lambda self, **kw: np.zeros(self.n))
    batch = ta.allocator("qp", cfg).allocate_batch(W)
    ref = [ta.allocator("qp", cfg).allocate(w) for w in W]
    _assert_rows_are_allocate(batch, ref)
    sat = batch.status == "saturated"
    assert sat.sum() >= 20 and (batch.fuel[sat] > 0).all()
    assert all(batch[i].backend != "daqp" for i in np.flatnonzero(sat))


def test_certificates_are_read_only_and_pickle():
    cfg = _layout("paper16")
    batch = ta.allocator("lp", cfg).allocate_batch(_mixed_demands(cfg, 40, seed=5))
    for arr in (batch.error_bound, batch.error_gap):
        assert arr.shape == (40,) and not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0.0
    again = pickle.loads(pickle.dumps(batch))
    np.testing.assert_array_equal(again.error_bound, batch.error_bound)
    np.testing.assert_array_equal(again.error_gap, batch.error_gap)
    assert not again.error_bound.flags.writeable and not again.error_gap.flags.writeable
    assert np.isfinite(again.error_bound).sum() == batch.counts()["saturated"] > 0

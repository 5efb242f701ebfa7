"""One allocator shared by four threads returns the serial answers and never crashes."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import thrustalloc as ta


def _demands(cfg: ta.ThrusterConfig, count: int, seed: int) -> np.ndarray:
    """Half within reach, half out of reach (up to 6x the attainable), a few huge."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, 0.6, (count, cfg.n)) * cfg.f_max
    w = u @ cfg.D.T
    w[rng.random(count) < 0.5] *= 6.0
    w[::97] *= 1e12
    return w


def _run_threaded(alloc: ta.Allocator, demands: np.ndarray) -> list[ta.Allocation]:
    with ThreadPoolExecutor(max_workers=4) as pool:
        return list(pool.map(alloc.allocate, demands, chunksize=1))


@pytest.mark.parametrize(
    "name, backend",
    [("lp", None), ("lp", "highs"), ("qp", None), ("qp", "qpsolvers:quadprog")],
)
def test_four_threads_give_the_serial_answers(paper16, name, backend):
    opts = {} if backend is None else {"backend": backend}
    demands = _demands(paper16, 400 if backend is None else 160, seed=11)
    alone = ta.allocator(name, paper16, **opts)
    serial = [alone.allocate(w) for w in demands]
    shared = ta.allocator(name, paper16, **opts)
    threaded = _run_threaded(shared, demands)
    statuses = {r.status for r in threaded}
    assert statuses <= {ta.Status.OPTIMAL, ta.Status.SATURATED}
    assert {ta.Status.OPTIMAL, ta.Status.SATURATED} <= statuses
    # the warm-started simplex (lp default) settles ties within its tolerances by
    # history: thrusts agree to round-off of the saturated phases' error band
    if name == "qp":
        atol = 1e-9 * paper16.f_max.max()
    else:
        atol = 1e-15 if backend is not None else 1e-8 * paper16.f_max.max()
    for k, (a, b) in enumerate(zip(threaded, serial)):
        np.testing.assert_array_equal(a.requested, demands[k])
        assert a.status is b.status, k
        assert a.backend == b.backend, k
        np.testing.assert_allclose(a.thrusts, b.thrusts, rtol=0, atol=atol, err_msg=str(k))


def test_threads_on_pinv_and_a_failed_layout(paper16):
    from thrustalloc.allocators.failed import failed_allocator

    demands = _demands(paper16, 200, seed=5)
    for make in (
        lambda: ta.allocator("pinv", paper16),
        lambda: failed_allocator("lp", paper16, failed=["T1"]),
    ):
        alone = make()
        serial = [alone.allocate(w) for w in demands]
        threaded = _run_threaded(make(), demands)
        for a, b in zip(threaded, serial):
            assert a.status is b.status
            # lp: the warm-started simplex agrees to round-off (see above)
            np.testing.assert_allclose(a.thrusts, b.thrusts, rtol=0, atol=1e-8 * 0.04)

import numpy as np
import pytest
from conftest import random_layout

import thrustalloc as ta
from thrustalloc.diagnostics import iter_subsets, subset_rank


def test_pinv_reproduces_the_demand_on_full_rank_subsets(paper16, table1):
    rng = np.random.default_rng(0)
    subsets = next(iter_subsets(16, 8))
    full = subsets[subset_rank(paper16, subsets) == 6]
    for s in full[rng.choice(len(full), 20, replace=False)]:
        alloc = ta.allocator("pinv", paper16, subset=s.tolist())
        for _, w in table1:
            result = alloc.allocate(w)
            np.testing.assert_allclose(result.achieved, w, atol=1e-14)
            assert set(result.active) <= set(s.tolist())
            np.testing.assert_array_equal(np.delete(result.thrusts, s), 0.0)
            np.testing.assert_allclose(
                result.thrusts[s], np.linalg.lstsq(paper16.D[:, s], w, rcond=None)[0], atol=1e-14
            )


def test_pinv_reports_out_of_limits_on_every_paper_demand_and_never_clips(paper16, table1):
    with pytest.warns(UserWarning, match="positively span"):
        best7 = ta.allocator("pinv", paper16, subset_size=7)
    for alloc in (ta.allocator("pinv", paper16), best7):
        for _, w in table1:
            result = alloc.allocate(w)
            assert result.status is ta.Status.OUT_OF_LIMITS
            assert not result.valid
            neg = np.flatnonzero(result.thrusts < -ta.LIMIT_RTOL * paper16.f_max)
            assert neg.size > 0
            for i in neg:
                assert f"{paper16.names[i]} = " in result.message
            np.testing.assert_allclose(result.achieved, w, atol=1e-14)
            with pytest.raises(ta.AllocationError, match="out_of_limits"):
                result.raise_for_status()


def test_pinv_over_limit_is_named():
    rng = np.random.default_rng(1)
    cfg = random_layout(rng, 12, f_max=0.01)
    alloc = ta.allocator("pinv", cfg)
    result = alloc.allocate(cfg.D @ np.full(12, 0.5))  # needs 0.5 N each
    assert result.status is ta.Status.OUT_OF_LIMITS
    assert "> f_max" in result.message


def test_pinv_subset_size_picks_the_smallest_cdop_subset(paper16):
    with pytest.warns(UserWarning, match="do not positively span"):
        alloc = ta.allocator("pinv", paper16, subset_size=7)
    np.testing.assert_array_equal(alloc.indices, ta.smallest_cdop_subset(paper16, 7))
    result = alloc.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    assert result.cdop == pytest.approx(ta.cdop(paper16, result.active))
    assert result.cdop <= ta.cdop(paper16, alloc.indices) + 1e-12


def test_pinv_rank_deficient_subset_warns_and_fails_on_unreachable_demand(paper16):
    with pytest.warns(UserWarning, match="rank"):
        alloc = ta.allocator("pinv", paper16, subset=["T1", "T2", "T3"])
    result = alloc.allocate([0, 0, 0, 0, 0, 0.01])
    assert result.status is ta.Status.FAILED


def test_allocation_is_immutable_and_carries_its_provenance(paper16):
    result = ta.allocator("pinv", paper16).allocate([0, 0, 0, 0.01, 0.01, 0.02])
    with pytest.raises(ValueError, match="assignment destination is read-only"):
        result.thrusts[0] = 1.0
    with pytest.raises(AttributeError, match="cannot assign to field"):
        result.status = ta.Status.OPTIMAL
    assert result.allocator == "pinv" and result.solve_time > 0
    assert dict(result.options) == {"subset": None, "subset_size": None}
    assert result.fuel == pytest.approx(result.thrusts.sum())


def test_registry_and_bad_options(paper16):
    assert "pinv" in ta.available_allocators()
    with pytest.raises(ta.OptionError, match="unknown allocator 'nope'.*pinv"):
        ta.allocator("nope", paper16)
    with pytest.raises(TypeError, match="unknown option 'sbset'"):
        ta.allocator("pinv", paper16, sbset=[1])
    with pytest.raises(ta.OptionError, match="not both"):
        ta.allocator("pinv", paper16, subset=[1], subset_size=7)


def test_wrong_wrench_raises_value_error_at_once(paper16):
    alloc = ta.allocator("pinv", paper16)
    with pytest.raises(ValueError, match="expected shape"):
        alloc.allocate([1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        alloc.allocate([np.nan] * 6)

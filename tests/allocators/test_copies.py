"""Pickling, deep copies, processes and immutability of layouts, allocators and results."""

from __future__ import annotations

import copy
import multiprocessing
import pickle

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.allocators.failed import failed_allocator

DEMANDS = np.array(
    [
        [0.003, 0.004, 0.005, 0.01, 0.02, 0.03],
        [0.0, 0.0, 0.0, 0.2, 0.0, 0.0],  # out of reach
        [0.004, 0.001, 0.012, 0.08, 0.02, 0.01],
        [0.0, 0.0, 0.0, 1e19, 0.0, 0.0],
    ]
)


def _allocators(cfg: ta.ThrusterConfig) -> dict[str, ta.Allocator]:
    out = {name: ta.allocator(name, cfg) for name in ta.available_allocators()}
    out["lp-highs"] = ta.allocator("lp", cfg, backend="highs", weights=np.linspace(1, 2, cfg.n))
    out["qp-options"] = ta.allocator(
        "qp", cfg, eps=1e-5, solver_settings={"iter_limit": 500}, fallbacks=["highs"]
    )
    out["pinv-subset"] = ta.allocator("pinv", cfg, subset=list(range(12)))
    out["failed-lp"] = failed_allocator("lp", cfg, failed=["T1"], stuck={"T5": 0.01})
    out["failed-qp"] = failed_allocator("qp", cfg, failed=["T3"])
    return out


def _same(a: ta.Allocation, b: ta.Allocation) -> None:
    """Same answer; thrusts to the solvers' tolerance (warm starts change round-off)."""
    assert a.status is b.status
    assert a.allocator == b.allocator and a.backend == b.backend
    np.testing.assert_allclose(a.thrusts, b.thrusts, rtol=0, atol=1e-9 * a.config.f_max.max())
    assert a.fuel == pytest.approx(b.fuel, rel=1e-9, abs=1e-12)
    np.testing.assert_array_equal(a.requested, b.requested)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_every_allocator_copies_and_gives_the_same_answers(paper16, how):
    for key, alloc in _allocators(paper16).items():
        clone = pickle.loads(pickle.dumps(alloc)) if how == "pickle" else copy.deepcopy(alloc)
        assert type(clone) is type(alloc), key
        assert dict(clone.options) == dict(alloc.options), key
        assert clone.backend == alloc.backend
        for wrench in DEMANDS:
            _same(clone.allocate(wrench), alloc.allocate(wrench))


def test_a_copy_has_its_own_solver_state(paper16):
    lp = ta.allocator("lp", paper16, backend="highs")
    clone = copy.deepcopy(lp)
    assert clone._stages[0].problems[0] is not lp._stages[0].problems[0]
    assert clone._lock is not lp._lock


def test_every_allocation_pickles_and_deep_copies(paper16):
    for alloc in _allocators(paper16).values():
        for wrench in DEMANDS:
            result = alloc.allocate(wrench)
            result.achieved  # noqa: B018  (cached values travel too)
            for clone in (pickle.loads(pickle.dumps(result)), copy.deepcopy(result)):
                _same(clone, result)
                assert clone.message == result.message
                assert clone.fallback_reason == result.fallback_reason
                assert dict(clone.options) == dict(result.options)
                with pytest.raises(TypeError, match="does not support item assignment"):
                    clone.options["x"] = 1  # type: ignore[index]
                assert not clone.thrusts.flags.writeable
                with pytest.raises(ValueError, match="cannot set WRITEABLE flag"):
                    clone.thrusts.setflags(write=True)
                np.testing.assert_allclose(clone.achieved, result.achieved, atol=1e-15)


def test_configs_pickle_with_arrays_that_stay_read_only(paper16):
    clone = pickle.loads(pickle.dumps(paper16))
    for field in ("positions", "directions", "f_min", "f_max", "com", "A", "B", "D"):
        arr = getattr(clone, field)
        np.testing.assert_array_equal(arr, getattr(paper16, field))
        with pytest.raises(ValueError, match="cannot set WRITEABLE flag"):
            arr.setflags(write=True)


def test_allocators_work_across_a_spawn_process_pool(paper16):
    ctx = multiprocessing.get_context("spawn")
    allocs = [ta.allocator("lp", paper16), ta.allocator("qp", paper16)]
    allocs.append(failed_allocator("lp", paper16, failed=["T2"]))
    with ctx.Pool(2) as pool:
        for alloc in allocs:
            remote = pool.map(alloc.allocate, list(DEMANDS))
            for got, wrench in zip(remote, DEMANDS):
                _same(got, alloc.allocate(wrench))


# ---------------------------------------------------------------- immutability
def _public_arrays(obj: object) -> list[tuple[str, np.ndarray]]:
    out = []
    for name in dir(obj):
        if name.startswith("_"):
            continue
        try:
            value = getattr(obj, name)
        except Exception:  # a property that needs state (cdop of a failed answer)
            continue
        if isinstance(value, np.ndarray):
            out.append((name, value))
    return out


def test_no_public_array_can_be_made_writeable_again(paper16):
    objects: list[object] = [paper16]
    for alloc in _allocators(paper16).values():
        objects.append(alloc)
        objects.append(alloc.allocate(DEMANDS[0]))
        if hasattr(alloc, "layout"):
            objects.append(alloc.layout)
    seen = 0
    for obj in objects:
        for name, arr in _public_arrays(obj):
            seen += 1
            assert not arr.flags.writeable, (type(obj).__name__, name)
            with pytest.raises(ValueError, match="cannot set WRITEABLE flag"):
                arr.setflags(write=True)
            base = arr.base
            while isinstance(base, np.ndarray):
                with pytest.raises(ValueError, match="cannot set WRITEABLE flag"):
                    base.setflags(write=True)
                base = base.base
    assert seen > 30


def test_writing_to_d_is_refused_and_answers_stay_right(paper16):
    with pytest.raises(ValueError, match="cannot set WRITEABLE flag"):
        paper16.D.setflags(write=True)
    with pytest.raises(ValueError, match="assignment destination is read-only"):
        paper16.D[0, 0] = 5.0
    result = ta.allocator("lp", paper16).allocate(DEMANDS[0])
    np.testing.assert_allclose(result.achieved, DEMANDS[0], atol=1e-12)


def test_nullspace_vector_is_read_only_and_not_settable(paper16):
    ns = ta.allocator("nullspace", paper16)
    v = ns.null_vector
    with pytest.raises(ValueError, match="assignment destination is read-only"):
        v[0] = 1.0
    with pytest.raises(ValueError, match="cannot set WRITEABLE flag"):
        v.setflags(write=True)
    with pytest.raises(AttributeError, match="cannot be set after construction"):
        ns.null_vector = np.ones(paper16.n)  # type: ignore[misc]
    assert ns.allocate(DEMANDS[0]).status is ta.Status.OPTIMAL


@pytest.mark.parametrize("name", ["pinv", "lp", "qp", "nullspace"])
def test_public_attributes_of_an_allocator_cannot_be_set(paper16, name):
    alloc = ta.allocator(name, paper16)
    before = alloc.allocate(DEMANDS[2])
    for attr in ("config", *alloc.option_names(), "anything_new"):
        with pytest.raises(AttributeError, match="cannot be set after construction"):
            setattr(alloc, attr, None)
    after = alloc.allocate(DEMANDS[2])
    _same(before, after)
    assert alloc.config is paper16
    assert not alloc.f_max.flags.writeable
    np.testing.assert_array_equal(alloc.f_max, paper16.f_max)

"""Limits changed by one thread while others read, pickle, batch or copy: one whole set.

One thread flips :meth:`set_limits` between two sets of limits; the others read
``limits``, pickle the allocator and run batches. Every read is one of the two sets,
every pickle loads and holds one of them, every batch's rows are all those of one set
(each checked against an allocator that had only that set) and ``batch.f_min`` /
``f_max`` are that set. Copies (pickle, ``copy.copy``, ``copy.deepcopy``) keep the
rate limit's previous command: the copy and the original answer alike, call after call.
The thread switch interval is shortened so the interleavings happen within a test.
"""

from __future__ import annotations

import copy
import pickle
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.allocators.failed import failed_allocator

STUCK = ({"T1": 0.02}, {"T1": 0.02})  # T1 stuck on at 0.02 N
OFF = ({"T1": 0.0}, {"T1": 0.0})  # T1 off
DERATED = ({"T1": 0.0, "T2": 0.0}, {"T1": 0.01, "T2": 0.005})  # nothing held fixed
RATED = ({"T1": 0.0, "T2": 0.0}, {"T1": 0.04, "T2": 0.04})

#: How long each race runs, s.
RACE_SECONDS = 0.5
#: Reads between two pickles (an onoff copy takes a second to build its MILPs).
PICKLE_EVERY = {"onoff": 4000}

BUILDERS: dict[str, Callable[[ta.ThrusterConfig], ta.Allocator]] = {
    "lp": lambda c: ta.allocator("lp", c),
    "lp-highs": lambda c: ta.allocator("lp", c, backend="highs"),
    "qp": lambda c: ta.allocator("qp", c),
    "pinv": lambda c: ta.allocator("pinv", c),
    "nullspace": lambda c: ta.allocator("nullspace", c),
    "onoff": lambda c: ta.allocator("onoff", c),
    "failed-lp": lambda c: failed_allocator("lp", c, failed=["T9"]),
    "failed-qp-inner": lambda c: inner_failed("qp", c),
}


def inner_failed(name: str, cfg: ta.ThrusterConfig) -> ta.Allocator:
    """A FailedAllocator around an allocator for the working thrusters."""
    layout = ta.apply_failures(cfg, ["T9"])
    return ta.FailedAllocator(layout, ta.allocator(name, layout.working))


@contextmanager
def fast_switching() -> Iterator[None]:
    """Threads switch every microsecond: races show within a short test."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        yield
    finally:
        sys.setswitchinterval(old)


def _yield(*_: object) -> None:
    time.sleep(0)  # hands the interpreter to the other threads


def flipper(alloc: object, sets: tuple, stop: threading.Event) -> threading.Thread:
    """A thread flipping the limits that lets the others run at every Python call it makes.

    Every state ``set_limits`` passes through is then seen by the other threads.
    """

    def run() -> None:
        sys.setprofile(_yield)
        k = 0
        try:
            while not stop.is_set():
                alloc.set_limits(*sets[k % 2])  # type: ignore[attr-defined]
                k += 1
        finally:
            sys.setprofile(None)

    return threading.Thread(target=run, daemon=True)


def limit_arrays(make: Callable, cfg: ta.ThrusterConfig, sets: tuple) -> list[tuple]:
    """``limits`` of an allocator given each set alone."""
    out = []
    for one in sets:
        alloc = make(cfg)
        alloc.set_limits(*one)
        out.append(tuple(np.array(a) for a in alloc.limits))
    return out


def which(expected: list[tuple], got: tuple) -> int | None:
    """Index of the set ``got`` is, or None when it is neither."""
    for k, (lo, hi) in enumerate(expected):
        if np.array_equal(got[0], lo) and np.array_equal(got[1], hi):
            return k
    return None


def flight_builder() -> Callable[[ta.ThrusterConfig], object] | None:
    from thrustalloc.flight import FlightAllocator, find_compiler

    if find_compiler() is None:
        return None
    return lambda c: FlightAllocator(c)


@pytest.mark.parametrize("key", [*BUILDERS, "flight"])
def test_limits_and_pickles_are_always_one_whole_set(paper16, key):
    make = flight_builder() if key == "flight" else BUILDERS[key]
    if make is None:
        pytest.skip("no C compiler for the flight code")
    alloc = make(paper16)
    sets = (STUCK, OFF)
    expected = limit_arrays(make, paper16, sets)
    alloc.set_limits(*OFF)
    stop = threading.Event()
    seen: list[tuple] = []
    dumps: list[bytes] = []
    with fast_switching():
        t = flipper(alloc, sets, stop)
        t.start()
        end = time.perf_counter() + RACE_SECONDS
        try:
            while time.perf_counter() < end:
                seen.append(alloc.limits)
                if len(seen) % PICKLE_EVERY.get(key, 8) == 1:
                    dumps.append(pickle.dumps(alloc))
        finally:
            stop.set()
            t.join()
    torn_reads = sum(which(expected, got) is None for got in seen)
    torn_pickles = 0
    for blob in dumps:
        try:
            twin = pickle.loads(blob)
        except ta.ThrustAllocError:
            torn_pickles += 1
            continue
        torn_pickles += which(expected, twin.limits) is None
    reads, pickles = len(seen), len(dumps)
    assert pickles >= (1 if key in PICKLE_EVERY else 20)
    assert (torn_reads, torn_pickles) == (0, 0), (
        f"{key}: {torn_reads} of {reads} limits reads and {torn_pickles} of {pickles} "
        "pickles were neither set"
    )


def references(name: str, cfg: ta.ThrusterConfig, sets: tuple, W: np.ndarray) -> list:
    """The batch under each set alone, from allocators that never saw the other."""
    out = []
    for one in sets:
        alloc = BUILDERS[name](cfg)
        alloc.set_limits(*one)
        out.append([alloc.allocate(w) for w in W])
    return out


def batch_sets(cfg: ta.ThrusterConfig, refs: list, batch: object) -> set[int]:
    """The sets whose answers are every row of ``batch`` (empty: mixed, or neither)."""
    tol = 1e-9 * float(cfg.f_max.max())
    return {
        k
        for k, ref in enumerate(refs)
        if all(
            batch.status[i] == a.status.value  # type: ignore[attr-defined]
            and np.allclose(batch.thrusts[i], a.thrusts, rtol=0, atol=tol)  # type: ignore[attr-defined]
            for i, a in enumerate(ref)
        )
    }


@pytest.mark.parametrize("name", ["lp", "qp", "nullspace", "pinv", "failed-lp"])
@pytest.mark.parametrize("pair", ["held", "derated"])
def test_a_batch_racing_set_limits_sees_one_whole_set(paper16, name, pair):
    sets = (STUCK, OFF) if pair == "held" else (DERATED, RATED)
    rng = np.random.default_rng(4)
    u = rng.uniform(0, 0.5, (40, paper16.n)) * paper16.f_max
    W = u @ paper16.D.T
    W[::5] *= 4.0  # some out of reach
    refs = references(name, paper16, sets, W)
    expected = limit_arrays(BUILDERS[name], paper16, sets)
    alloc = BUILDERS[name](paper16)
    alloc.set_limits(*sets[1])
    stop = threading.Event()
    mixed, wrong_limits, batches = 0, 0, 0
    example = None
    with fast_switching():
        t = flipper(alloc, sets, stop)
        t.start()
        end = time.perf_counter() + 1.0
        try:
            while time.perf_counter() < end or batches < 5:
                batch = alloc.allocate_batch(W)
                batches += 1
                ks = batch_sets(paper16, refs, batch)
                mixed += not ks
                if not ks and example is None:
                    example = [
                        [
                            i
                            for i, a in enumerate(ref)
                            if batch.status[i] != a.status.value
                            or not np.allclose(batch.thrusts[i], a.thrusts, atol=1e-11)
                        ]
                        for ref in refs
                    ]
                wrong_limits += which(expected, (batch.f_min, batch.f_max)) not in ks
        finally:
            stop.set()
            t.join()
    assert (mixed, wrong_limits) == (0, 0), (
        f"{name}: {mixed} of {batches} batches mix the two sets of limits, {wrong_limits} "
        "report limits other than their rows'",
        example,
    )


RATE_DEMANDS = (np.array([0, 0, 0, 0.05, 0, 0]), np.array([0, 0, 0, -0.05, 0, 0]))


def rate_limited() -> dict[str, Callable[[ta.ThrusterConfig], object]]:
    out: dict[str, Callable[[ta.ThrusterConfig], object]] = {
        "lp": lambda c: ta.allocator("lp", c, max_rate=0.02, dt=0.1),
        "lp-highs": lambda c: ta.allocator("lp", c, max_rate=0.02, dt=0.1, backend="highs"),
        "qp": lambda c: ta.allocator("qp", c, max_rate=0.02, dt=0.1),
        "failed-lp": lambda c: failed_allocator("lp", c, failed=["T3"], max_rate=0.02, dt=0.1),
    }
    flight = flight_builder()
    if flight is not None:
        from thrustalloc.flight import FlightAllocator

        out["flight"] = lambda c: FlightAllocator(c, max_rate=0.02, dt=0.1)
    return out


@pytest.mark.parametrize("how", ["pickle", "copy", "deepcopy"])
@pytest.mark.parametrize("key", list(rate_limited()))
def test_a_copy_keeps_the_previous_command_of_the_rate_limit(paper16, key, how):
    a = rate_limited()[key](paper16)
    a.allocate(RATE_DEMANDS[0])
    copier = {"pickle": lambda x: pickle.loads(pickle.dumps(x)), "copy": copy.copy}
    b = copier.get(how, copy.deepcopy)(a)
    assert b is not a
    np.testing.assert_array_equal(b.f_min, a.f_min)  # the window of the last call
    np.testing.assert_array_equal(b.limits[1], a.limits[1])
    tol = 1e-9 * float(paper16.f_max.max())
    largest_step = 0.0
    prev = None
    for k in range(200):
        x, y = a.allocate(RATE_DEMANDS[1]), b.allocate(RATE_DEMANDS[1])
        assert x.status is y.status, (key, how, k)
        np.testing.assert_allclose(y.thrusts, x.thrusts, rtol=0, atol=tol, err_msg=f"{key} {k}")
        if prev is not None:
            largest_step = max(largest_step, float(np.abs(y.thrusts - prev).max()))
        prev = y.thrusts
    assert largest_step <= 0.002 * (1 + 1e-9)  # the copy keeps max_rate * dt


def test_a_copy_keeps_the_previous_command_set_by_hand(paper16):
    a = ta.allocator("qp", paper16, max_rate=0.02, dt=0.1)
    a.set_previous(np.full(paper16.n, 0.03))
    b = copy.deepcopy(a)
    x, y = a.allocate(RATE_DEMANDS[1]), b.allocate(RATE_DEMANDS[1])
    np.testing.assert_allclose(y.thrusts, x.thrusts, rtol=0, atol=1e-12)
    assert float(x.thrusts.min()) >= 0.028 - 1e-12  # within 2 mN of the 0.03 N set by hand
    a.set_previous(None)
    c = pickle.loads(pickle.dumps(a))
    np.testing.assert_allclose(
        c.allocate(RATE_DEMANDS[0]).thrusts, a.allocate(RATE_DEMANDS[0]).thrusts, atol=1e-12
    )


def test_a_batch_racing_copies_and_set_limits_stays_whole(paper16):
    """Copies taken while a rate-limited allocator runs batches and limits flip."""
    a = ta.allocator("lp", paper16, max_rate=0.02, dt=0.1)
    sets = (DERATED, RATED)
    expected = limit_arrays(lambda c: ta.allocator("lp", c), paper16, sets)
    a.set_limits(*sets[1])
    stop = threading.Event()
    bad = 0
    with fast_switching():
        t = flipper(a, sets, stop)
        t.start()
        try:
            for _ in range(30):
                a.allocate_batch(np.tile(RATE_DEMANDS[0], (5, 1)))
                twin = copy.deepcopy(a)
                bad += which(expected, twin.limits) is None
        finally:
            stop.set()
            t.join()
    assert bad == 0

"""Limits changed while other threads allocate, batch, copy and read: count mixed answers.

For each allocator, one thread flips ``set_limits`` between two sets of limits (a
thruster stuck on at 0.02 N and the same thruster off; then two derated sets that hold
nothing fixed) while four threads share the allocator:

* ``allocate``: each answer must be the answer of an allocator that only ever had one
  of the two sets (same status, thrusts within 1e-8 ``f_max``, 1e-6 for qp);
* ``batch``: ``allocate_batch`` of 16 rows: every row the answer of one and the same
  set, and ``batch.f_min`` / ``f_max`` that set;
* ``copy``: ``pickle`` round trip, ``copy.copy`` or ``copy.deepcopy``: the copy loads,
  its ``limits`` are one whole set and it answers a demand as that set does;
* ``limits``: ``alloc.limits`` and ``alloc.in_force`` are one whole set.

A call counts once (a batch row counts as a call). Reported per allocator: calls,
``mixed`` (an answer, batch, copy or read of neither set, or of two), exceptions.

Run: ``python benchmarks/stress_limits.py [--calls 5000] [--full]`` (``--full``: 10^5
threaded calls per allocator). Also run by ``benchmarks/stress.py``. Exit code 1 on
any mixed answer or exception.
"""

from __future__ import annotations

import argparse
import copy
import pickle
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import thrustalloc as ta

HELD = (({"T1": 0.02}, {"T1": 0.02}), ({"T1": 0.0}, {"T1": 0.0}))
DERATED = (
    ({"T1": 0.0, "T2": 0.0}, {"T1": 0.01, "T2": 0.005}),
    ({"T1": 0.0, "T2": 0.0}, {"T1": 0.04, "T2": 0.04}),
)
BUILDERS: dict[str, Callable[[ta.ThrusterConfig], Any]] = {
    "lp": lambda c: ta.allocator("lp", c),
    "qp": lambda c: ta.allocator("qp", c),
    "pinv": lambda c: ta.allocator("pinv", c),
    "nullspace": lambda c: ta.allocator("nullspace", c),
    "failed-lp": lambda c: ta.failed_allocator("lp", c, failed=["T9"]),
}
BATCH = 16


def demands(cfg: ta.ThrusterConfig, k: int, seed: int = 3) -> np.ndarray:
    """Demands in reach, a fifth of them four times out of it."""
    rng = np.random.default_rng(seed)
    W = (rng.uniform(0, 0.5, (k, cfg.n)) * cfg.f_max) @ cfg.D.T
    W[::5] *= 4.0
    return W


class Reference:
    """The answers and limits of allocators that only ever had one of the two sets."""

    def __init__(self, name: str, cfg: ta.ThrusterConfig, sets: tuple, W: np.ndarray) -> None:
        self.tol = (1e-6 if name.startswith("qp") else 1e-8) * float(cfg.f_max.max())
        self.answers, self.limits = [], []
        for one in sets:
            alloc = BUILDERS[name](cfg)
            alloc.set_limits(*one)
            self.answers.append([alloc.allocate(w) for w in W])
            self.limits.append(tuple(np.array(x) for x in alloc.limits))

    def sets_of(self, i: int, status: str, thrusts: np.ndarray) -> set[int]:
        """The sets whose answer to demand ``i`` this is."""
        return {
            k
            for k, ref in enumerate(self.answers)
            if ref[i].status.value == status
            and np.allclose(thrusts, ref[i].thrusts, rtol=0, atol=self.tol)
        }

    def set_of(self, limits: tuple) -> int | None:
        for k, (lo, hi) in enumerate(self.limits):
            if np.array_equal(limits[0], lo) and np.array_equal(limits[1], hi):
                return k
        return None


def race(name: str, cfg: ta.ThrusterConfig, sets: tuple, calls: int) -> dict[str, int]:
    """Four threads on one allocator while a fifth flips its limits; see the module notes."""
    W = demands(cfg, 64)
    ref = Reference(name, cfg, sets, W)
    alloc = BUILDERS[name](cfg)
    alloc.set_limits(*sets[1])
    tally = {"calls": 0, "mixed": 0, "exceptions": 0}
    lock = threading.Lock()
    stop = threading.Event()
    rng = np.random.default_rng(5)
    copiers = (lambda a: pickle.loads(pickle.dumps(a)), copy.copy, copy.deepcopy)

    def count(n: int, mixed: int) -> None:
        with lock:
            tally["calls"] += n
            tally["mixed"] += mixed
            if tally["calls"] >= calls:
                stop.set()

    def one_call(kind: str, i: int) -> None:
        if kind == "allocate":
            a = alloc.allocate(W[i])
            count(1, not ref.sets_of(i, a.status.value, a.thrusts))
        elif kind == "batch":
            rows = (np.arange(BATCH) + i) % len(W)
            b = alloc.allocate_batch(W[rows])
            common = ref.set_of((b.f_min, b.f_max))
            for r, j in enumerate(rows):
                if common is None:
                    break
                if common not in ref.sets_of(int(j), str(b.status[r]), b.thrusts[r]):
                    common = None
            count(BATCH, common is None)
        elif kind == "copy":
            twin = copiers[i % 3](alloc)
            k = ref.set_of(twin.limits)
            a = twin.allocate(W[i])
            count(1, k is None or k not in ref.sets_of(i, a.status.value, a.thrusts))
        else:
            mixed = ref.set_of(alloc.limits) is None or ref.set_of(alloc.in_force) is None
            count(1, mixed)

    def work(kind: str, seed: int) -> None:
        r = np.random.default_rng(seed)
        while not stop.is_set():
            try:
                one_call(kind, int(r.integers(len(W))))
            except Exception as exc:
                with lock:
                    tally["exceptions"] += 1
                    if tally["exceptions"] == 1:
                        print(f"    {name}: {kind}: {type(exc).__name__}: {exc}")
                stop.set()

    def flip() -> None:
        k = 0
        while not stop.is_set():
            alloc.set_limits(*sets[k % 2])
            k += 1
            if rng.random() < 0.5:
                time.sleep(0)

    kinds = ("allocate", "batch", "copy", "limits")
    pool = [threading.Thread(target=work, args=(kind, s)) for s, kind in enumerate(kinds)]
    pool.append(threading.Thread(target=flip))
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # threads interleave finely
    try:
        for t in pool:
            t.start()
        for t in pool:
            t.join()
    finally:
        sys.setswitchinterval(old)
    return tally


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--calls", type=int, default=5_000, help="threaded calls per allocator")
    p.add_argument("--full", action="store_true", help="10^5 threaded calls per allocator")
    p.add_argument("--allocators", default=",".join(BUILDERS))
    args = p.parse_args(argv)
    calls = 100_000 if args.full else args.calls
    cfg = ta.load_config("paper16")
    print(
        f"set_limits racing allocate, batches, copies and reads (paper16, {calls} threaded "
        "calls per allocator, half with each pair of limit sets):"
    )
    bad = False
    for name in args.allocators.split(","):
        for label, sets in (("held", HELD), ("derated", DERATED)):
            t0 = time.perf_counter()
            res = race(name, cfg, sets, calls // 2)
            seconds = time.perf_counter() - t0
            print(f"  {name:10s} {label:8s} {res} in {seconds:.0f} s")
            bad |= bool(res["mixed"] or res["exceptions"])
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

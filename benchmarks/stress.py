"""Fuzz every allocator with wrenches of every kind and count the broken promises.

For each allocator, ``--per-allocator`` calls (default 10^6) spread over five layouts
(paper16; 14 thrusters in opposed pairs at 1e3 N; 20 random thrusters of 1e-3 N with
``f_min > 0`` on half; 10 thrusters that do not positively span; 30 random thrusters),
with demands drawn from these categories:

* valid: ``zero``, ``tiny`` (1e-300 scale), ``subnormal``, ``attainable`` (inside
  the attainable set by construction), ``boundary`` (the attainable boundary found by
  an LP, scaled by ``1 +- 1e-3 .. 1e-9``), ``out_of_reach``, ``huge`` (up to 1e308),
  ``max`` (``+-1.7e308`` in every component), ``mixed`` (random signs and exponents),
  ``typed`` (lists of ints, tuples, float32 and int arrays);
* invalid: NaN, inf, strings, bytes, ragged lists, object arrays, complex, masked
  arrays, bools, ``10**400``, wrong lengths, ``None``.

Violations counted per allocator:

* ``lying status``: ``optimal`` with a wrench error above the allocator's bound;
  ``saturated`` for a demand inside the attainable set (by a relative margin of at
  least 1e-5); ``out_of_limits`` with every thrust within limits; ``failed`` from
  nullspace on a positively spanning layout;
* ``no answer``: ``failed`` or ``out_of_limits`` from an allocator that claims the
  limits (lp, qp) on a valid demand;
* ``out of bounds`` / ``non-finite``: thrusts of an ``optimal`` or ``saturated``
  answer (and, for lp and qp, of any answer);
* ``unexpected exception``: anything but ``DemandError`` for invalid input, anything
  at all for valid input; ``invalid accepted``: an invalid input that was answered;
* ``over 10 ms``: calls slower than 10 ms of wall-clock time, and of CPU time of the
  calling thread (the second is immune to a loaded machine). Objects built at
  start-up are frozen (``gc.freeze``), as a control loop would do, so that a garbage
  collection of them is not charged to a call.

Then a threads check (``--thread-calls`` demands allocated by 4 threads sharing one
allocator, compared with a serial run of a fresh one; run in a subprocess so a crash
is reported, not suffered), a pickling check (a pickled and restored allocator, and
a deep copy, answer ``--pickle-calls`` demands as the original does) and the limits
races of ``benchmarks/stress_limits.py`` (``set_limits`` flipped while threads
allocate, batch, copy and read: ``--limit-calls`` threaded calls per allocator, 0
mixed answers; ``--limits-full`` for 10^5).

Answers are compared as the soak script does: same status; lp fuel to 1e-9
relative (plus 1e-12 of the total rated thrust, for fuels of round-off size); qp
thrusts to 1e-6 f_max; pinv and nullspace thrusts to 1e-9 f_max.

Run: ``python benchmarks/stress.py [--per-allocator 1000000] [--quick]``. Exit code 1
when lp or qp has any violation (or any allocator fails the threads or pickle check).
"""

from __future__ import annotations

import argparse
import collections
import copy
import gc
import json
import math
import pickle
import subprocess
import sys
import threading
import time
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.allocators.verdict import WRENCH_RTOL, wrench_scale

SLOW_S = 0.010
#: HiGHS tolerances of the reference LPs (scipy's defaults are 1e-7).
TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
CLAIM_LIMITS = ("lp", "qp")
VALID = (ta.Status.OPTIMAL, ta.Status.SATURATED)

VIOLATIONS = (
    "lying status",
    "no answer",
    "out of bounds",
    "non-finite",
    "unexpected exception",
    "invalid accepted",
    "over 10 ms (wall)",
    "over 10 ms (cpu)",
)


# ------------------------------------------------------------------------------ layouts
def _layout(
    seed: int, n: int, kind: str, f_max: float, spread: bool, f_min_frac: float
) -> ta.ThrusterConfig:
    rng = np.random.default_rng(seed)
    if kind == "pairs":
        half = rng.normal(size=(n // 2, 3))
        dirs = np.vstack([half, -half])
        p = rng.uniform(-1, 1, size=(n // 2, 3))
        pos = np.vstack([p, p])
    else:
        dirs = rng.normal(size=(n, 3))
        pos = rng.uniform(-1, 1, size=(n, 3))
        if kind == "halfspace":
            dirs[:, 2] = np.abs(dirs[:, 2]) + 0.05
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    fm = f_max * (rng.uniform(0.5, 2.0, n) if spread else np.ones(n))
    f_min = np.where(rng.random(n) < 0.5, f_min_frac * fm, 0.0)
    return ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(n)),
        positions=pos,
        directions=dirs,
        f_max=fm,
        f_min=f_min,
    )


def layouts() -> dict[str, ta.ThrusterConfig]:
    """The fixed layouts every allocator is fuzzed on."""
    return {
        "paper16": ta.load_config("paper16"),
        "pairs14-1e3N": _layout(11, 14, "pairs", 1e3, True, 0.0),
        "random20-1e-3N-fmin": _layout(12, 20, "random", 1e-3, True, 0.2),
        "halfspace10": _layout(13, 10, "halfspace", 1.0, False, 0.0),
        "random30": _layout(14, 30, "random", 1.0, True, 0.0),
    }


@dataclass
class Geometry:
    """What a layout can make, found once by independent LPs (scipy's HiGHS)."""

    cfg: ta.ThrusterConfig
    centre: np.ndarray  # D F for F mid-box: attainable
    directions: np.ndarray  # (k, 6) unit directions
    steps: np.ndarray  # (k,) largest t with centre + t d attainable
    zero_reachable: bool
    zero_interior: bool
    f_ref: float
    row: np.ndarray  # Wv / f_ref
    M: np.ndarray  # row-weighted D * f_max
    scale: float  # wrench_scale(cfg)
    spanning: bool  # the thrusters positively span the wrench space

    @classmethod
    def of(cls, cfg: ta.ThrusterConfig, k: int = 64, seed: int = 0) -> Geometry:
        f_ref = float(cfg.f_max.max())
        row = wrench_weights(cfg) / f_ref
        M = row[:, None] * cfg.D * cfg.f_max
        lo = cfg.f_min / cfg.f_max
        centre = cfg.D @ (0.5 * (cfg.f_min + cfg.f_max))
        rng = np.random.default_rng(seed)
        dirs = rng.normal(size=(k, 6))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        steps = np.empty(k)
        n = cfg.n
        bounds = [(x, 1.0) for x in lo] + [(0, None)]
        c = np.zeros(n + 1)
        c[-1] = -1
        for i, d in enumerate(dirs):
            A = np.hstack([M, -(row * d)[:, None]])
            res = linprog(
                c, A_eq=A, b_eq=row * centre, bounds=bounds, method="highs", options=TIGHT
            )
            assert res.status == 0, res.message
            steps[i] = res.x[-1]
        zero = linprog(
            np.zeros(n),
            A_eq=M,
            b_eq=np.zeros(6),
            bounds=bounds[:-1],
            method="highs",
            options=TIGHT,
        )
        zero_reachable = zero.status == 0
        spanning = ta.positive_span(cfg)
        zero_interior = bool(zero_reachable and np.all(cfg.f_min == 0) and spanning)
        return cls(
            cfg,
            centre,
            dirs,
            steps,
            zero_reachable,
            zero_interior,
            f_ref,
            row,
            M,
            wrench_scale(cfg),
            spanning,
        )


# ------------------------------------------------------------------------------ demands
#: (category, truth) -> ``truth`` is True (attainable), False (out of reach), None
#: (unknown: either verdict may be right) or "invalid".
VALID_CATEGORIES = (
    ("zero", 3),
    ("tiny", 3),
    ("subnormal", 3),
    ("attainable", 25),
    ("boundary", 20),
    ("out_of_reach", 15),
    ("huge", 8),
    ("max", 3),
    ("mixed", 5),
    ("typed", 5),
)
INVALID_WEIGHT = 10
BOUNDARY_DELTAS = (-1e-3, -1e-5, 1e-5, 1e-3, -1e-9, 0.0, 1e-9, -1e-12, 1e-12)
#: A demand this far inside (relative step) is attainable by a margin.
MARGIN = 1e-5


def invalid_inputs() -> list[tuple[str, Any]]:
    """Inputs that are not a real, finite array of six numbers."""
    masked = np.ma.masked_array([1.0, 2, 3, 4, 5, 6], mask=[0, 0, 1, 0, 0, 0])
    return [
        ("nan", [0.0, 0, 0, math.nan, 0, 0]),
        ("nan-array", np.full(6, np.nan)),
        ("inf", [0.0, 0, 0, 0, math.inf, 0]),
        ("-inf", np.array([-np.inf, 0, 0, 0, 0, 0])),
        ("string", "1 2 3 4 5 6"),
        ("string6", "123456"),
        ("strings", ["1", "2", "3", "4", "5", "6"]),
        ("bytes", b"\x00" * 48),
        ("bytes6", b"123456"),
        ("ragged", [[1.0, 2.0], [3.0], 4.0, 5.0, 6.0, 7.0]),
        ("ragged-list", [1.0, 2.0, [3.0, 4.0], 5.0, 6.0, 7.0]),
        ("object", np.array([1.0, 2.0, None, 4.0, 5.0, 6.0], dtype=object)),
        ("object-str", np.array([1.0, "a", 3.0, 4.0, 5.0, 6.0], dtype=object)),
        ("complex", np.array([1, 2, 3, 4, 5, 6 + 1e-3j])),
        ("complex-real", np.array([1, 2, 3, 4, 5, 6], dtype=complex)),
        ("masked", masked),
        ("bool", True),
        ("bools", [True, False, True, False, True, False]),
        ("bool-array", np.ones(6, dtype=bool)),
        ("10**400", [0, 0, 0, 10**400, 0, 0]),
        ("-10**400", [-(10**400), 0, 0, 0, 0, 0]),
        ("length5", [1.0, 2, 3, 4, 5]),
        ("length7", np.zeros(7)),
        ("matrix", np.zeros((6, 6))),
        ("none", None),
        ("dict", {"Tx": 1.0}),
        ("scalar", 1.0),
    ]


@dataclass
class Demand:
    category: str
    wrench: Any
    truth: bool | str | None


class DemandStream:
    """Reproducible fuzzed demands for one layout."""

    def __init__(self, geo: Geometry, seed: int) -> None:
        self.geo = geo
        self.rng = np.random.default_rng(seed)
        names = [c for c, _ in VALID_CATEGORIES] + ["invalid"]
        weights = np.array([w for _, w in VALID_CATEGORIES] + [INVALID_WEIGHT], float)
        self.names = names
        self.p = weights / weights.sum()
        self.invalid = invalid_inputs()

    def __iter__(self) -> Iterator[Demand]:
        while True:
            cats = self.rng.choice(len(self.names), size=4096, p=self.p)
            for c in cats:
                yield self.make(self.names[c])

    def make(self, cat: str) -> Demand:
        geo, rng, cfg = self.geo, self.rng, self.geo.cfg
        lo, hi = cfg.f_min, cfg.f_max
        if cat == "zero":
            return Demand(cat, np.zeros(6), geo.zero_reachable)
        if cat == "tiny":
            f = rng.uniform(lo, hi)
            truth = True if np.all(lo == 0) else None
            return Demand(cat, cfg.D @ f * 1e-300, truth)
        if cat == "subnormal":
            w = np.zeros(6)
            w[rng.integers(6)] = 5e-324 * rng.integers(-3, 4)
            return Demand(cat, w, True if geo.zero_interior else None)
        k = rng.integers(len(geo.steps))
        d, t = geo.directions[k], geo.steps[k]
        if cat == "attainable":
            if rng.random() < 0.5:
                return Demand(cat, cfg.D @ rng.uniform(lo, hi), None)  # may touch a face
            return Demand(cat, geo.centre + rng.uniform(0, 1 - MARGIN) * t * d, True)
        if cat == "boundary":
            delta = BOUNDARY_DELTAS[rng.integers(len(BOUNDARY_DELTAS))]
            truth = True if delta <= -MARGIN else (False if delta >= MARGIN else None)
            return Demand(f"{cat}{delta:+.0e}", geo.centre + (1 + delta) * t * d, truth)
        if cat == "out_of_reach":
            s = 1 + 10.0 ** rng.uniform(math.log10(MARGIN), 3)
            return Demand(cat, geo.centre + s * t * d, False)
        if cat == "huge":
            return Demand(cat, d * 10.0 ** rng.uniform(10, 308), False)
        if cat == "max":
            return Demand(cat, rng.choice([-1.7e308, 1.7e308], size=6), False)
        if cat == "mixed":
            w = rng.choice([-1.0, 1.0], 6) * 10.0 ** rng.uniform(-320, 308, size=6)
            return Demand(cat, w, None)
        if cat == "typed":
            w = geo.centre + rng.uniform(0, 0.5) * t * d
            form = rng.integers(4)
            if form == 0:
                return Demand(cat, [round(float(x)) for x in w], None)
            if form == 1:
                return Demand(cat, tuple(float(x) for x in w), True)
            if form == 2:
                return Demand(cat, w.astype(np.float32), None)
            return Demand(cat, np.round(w).astype(np.int64), None)
        name, value = self.invalid[rng.integers(len(self.invalid))]
        return Demand(f"invalid:{name}", value, "invalid")


# ------------------------------------------------------------------------------ checks
def optimal_error(geo: Geometry, alloc: ta.Allocator, a: ta.Allocation) -> float:
    """Wrench error of an answer relative to the documented bound of ``optimal``.

    lp, pinv, nullspace: ``max_j |(D F - C)_j| / (WRENCH_RTOL * wrench_scale)``; qp:
    ``|Wv (D F - C)|_2 / (residual_tol * f_ref)``.
    """
    cfg = geo.cfg
    with np.errstate(all="ignore"):
        if alloc.name == "qp":
            r = geo.M @ (a.thrusts / cfg.f_max) - geo.row * np.asarray(a.requested)
            return float(np.sqrt(r @ r)) / float(alloc.residual_tol)
        err = np.abs(cfg.D @ a.thrusts - a.requested).max()
        return float(err) / (WRENCH_RTOL * geo.scale)


def within(cfg: ta.ThrusterConfig, thrusts: np.ndarray) -> bool:
    slack = ta.LIMIT_RTOL * cfg.f_max
    return bool(np.all(thrusts >= cfg.f_min - slack) and np.all(thrusts <= cfg.f_max + slack))


def judge(geo: Geometry, alloc: ta.Allocator, dem: Demand, a: ta.Allocation) -> list[str]:
    """Violations (names from VIOLATIONS) of one answer to a valid demand."""
    cfg, out = geo.cfg, []
    status, thrusts = a.status, a.thrusts
    finite = bool(np.all(np.isfinite(thrusts)))
    inside = finite and within(cfg, thrusts)
    claims = alloc.name in CLAIM_LIMITS
    if status in VALID or claims:
        if not finite:
            out.append("non-finite")
        elif not inside:
            out.append("out of bounds")
    if claims and status not in VALID:
        out.append("no answer")
    lie = False
    if status is ta.Status.OPTIMAL:
        lie = not (optimal_error(geo, alloc, a) <= 1) or not finite
    elif status is ta.Status.SATURATED:
        lie = dem.truth is True
    elif status is ta.Status.OUT_OF_LIMITS:
        lie = inside
    elif status is ta.Status.FAILED and alloc.name == "nullspace":
        lie = geo.spanning and not a.message
    if lie:
        out.append("lying status")
    return out


@dataclass
class Tally:
    calls: int = 0
    counts: collections.Counter = field(default_factory=collections.Counter)
    statuses: collections.Counter = field(default_factory=collections.Counter)
    examples: dict = field(default_factory=dict)
    worst_wall: float = 0.0
    worst_cpu: float = 0.0

    def add(self, kind: str, layout: str, dem: Demand, detail: str) -> None:
        self.counts[kind] += 1
        key = (kind, dem.category.split(":")[0])
        if key not in self.examples:
            w = dem.wrench
            shown = w.tolist() if isinstance(w, np.ndarray) and w.size < 40 else w
            self.examples[key] = f"{layout} {dem.category} {shown!r:.160}: {detail:.200}"


def fuzz(name: str, calls: int, seed: int, geos: dict[str, Geometry]) -> Tally:
    """Run ``calls`` fuzzed demands through allocator ``name`` on every layout."""
    tally = Tally()
    per = [calls // len(geos) + (i < calls % len(geos)) for i in range(len(geos))]
    for (layout, geo), count in zip(geos.items(), per):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pinv warns about its subset, once
            alloc = ta.allocator(name, geo.cfg)
        stream = iter(DemandStream(geo, seed + zlib.crc32(layout.encode()) % 1000))
        for _ in range(count):
            dem = next(stream)
            tally.calls += 1
            c0, w0 = time.thread_time(), time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")  # a valid call must not warn either
                    a = alloc.allocate(dem.wrench)
            except ta.DemandError as exc:
                if dem.truth != "invalid":
                    tally.add("unexpected exception", layout, dem, f"DemandError: {exc}")
                continue
            except Exception as exc:
                tally.add("unexpected exception", layout, dem, f"{type(exc).__name__}: {exc}")
                continue
            wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
            tally.worst_wall = max(tally.worst_wall, wall)
            tally.worst_cpu = max(tally.worst_cpu, cpu)
            if wall > SLOW_S:
                tally.add("over 10 ms (wall)", layout, dem, f"{wall * 1e3:.1f} ms")
            if cpu > SLOW_S:
                tally.add("over 10 ms (cpu)", layout, dem, f"{cpu * 1e3:.1f} ms CPU")
            if dem.truth == "invalid":
                tally.add("invalid accepted", layout, dem, f"answered {a.status}")
                continue
            tally.statuses[str(a.status)] += 1
            for kind in judge(geo, alloc, dem, a):
                tally.add(kind, layout, dem, f"{a.status} {a.message}")
    return tally


# ------------------------------------------------------------------------------ compare
def same_answer(alloc: ta.Allocator, a: ta.Allocation, b: ta.Allocation) -> bool:
    """Two answers to one demand agree (status; lp fuel, other thrusts)."""
    if a.status is not b.status:
        return False
    cfg = alloc.config
    if a.status is ta.Status.FAILED:
        return True
    if alloc.name == "lp":
        # 1e-9 relative, with a floor of 1e-12 of the total rated thrust for fuels near 0
        fa, fb = a.fuel, b.fuel
        return abs(fa - fb) <= 1e-9 * max(abs(fa), abs(fb)) + 1e-12 * float(cfg.f_max.sum())
    atol = (1e-6 if alloc.name == "qp" else 1e-9) * cfg.f_max
    with np.errstate(all="ignore"):
        diff = np.abs(a.thrusts - b.thrusts)
    same_nan = np.isnan(a.thrusts) == np.isnan(b.thrusts)
    return bool(np.all(same_nan & ((diff <= atol) | np.isnan(diff) | (a.thrusts == b.thrusts))))


def valid_demands(geo: Geometry, count: int, seed: int) -> list[np.ndarray]:
    """Valid demands of every kind, in and out of reach (no invalid input)."""
    out: list[np.ndarray] = []
    for dem in DemandStream(geo, seed):
        if dem.truth != "invalid":
            out.append(np.asarray(dem.wrench, dtype=float))
            if len(out) == count:
                return out
    return out


def _run_threads(
    shared: ta.Allocator, demands: list[np.ndarray], threads: int
) -> tuple[list[ta.Allocation | None], list[str]]:
    """Allocate ``demands`` from ``threads`` threads at once, interleaved."""
    answers: list[ta.Allocation | None] = [None] * len(demands)
    errors: list[str] = []
    barrier = threading.Barrier(threads)

    def work(first: int) -> None:
        barrier.wait()
        for i in range(first, len(demands), threads):
            try:
                answers[i] = shared.allocate(demands[i])
            except Exception as exc:
                errors.append(f"{type(exc).__name__}: {exc}")

    pool = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    return answers, errors


def check_threads(name: str, calls: int, seed: int, threads: int = 4) -> dict[str, int]:
    """4 threads share one allocator; every answer must equal the serial run's."""
    result = {"calls": 0, "differ": 0, "exceptions": 0}
    for cfg in layouts().values():
        geo = Geometry.of(cfg)
        demands = valid_demands(geo, calls // len(layouts()), seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            serial_alloc = ta.allocator(name, cfg)
            shared = ta.allocator(name, cfg)
        serial = [serial_alloc.allocate(w) for w in demands]
        answers, errors = _run_threads(shared, demands, threads)
        result["calls"] += len(demands)
        result["exceptions"] += len(errors)
        for s, a in zip(serial, answers):
            if a is not None and not same_answer(shared, s, a):
                result["differ"] += 1
    return result


def check_pickle(name: str, calls: int, seed: int) -> dict[str, int]:
    """A pickled-and-restored allocator and a deep copy answer as the original."""
    result = {"calls": 0, "differ": 0, "errors": 0}
    warnings.simplefilter("ignore")  # warnings are counted by the fuzzing run
    for layout, cfg in layouts().items():
        geo = Geometry.of(cfg)
        demands = valid_demands(geo, calls // len(layouts()), seed + 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            original = ta.allocator(name, cfg)
        try:
            twins = [pickle.loads(pickle.dumps(original)), copy.deepcopy(original)]
        except Exception as exc:
            print(f"  {name} on {layout}: cannot pickle or copy: {type(exc).__name__}: {exc}")
            result["errors"] += 1
            continue
        for w in demands:
            a = original.allocate(w)
            result["calls"] += 1
            try:
                back = pickle.loads(pickle.dumps(a))
                if not same_answer(original, a, back):
                    result["differ"] += 1
                for twin in twins:
                    if not same_answer(original, a, twin.allocate(w)):
                        result["differ"] += 1
            except Exception as exc:
                result["errors"] += 1
                if result["errors"] == 1:
                    print(f"  {name} on {layout}: {type(exc).__name__}: {exc}")
    return result


# ------------------------------------------------------------------------------ report
def print_tally(name: str, tally: Tally, seconds: float) -> None:
    print(f"\n{name}: {tally.calls} calls in {seconds:.0f} s")
    print(
        "  statuses (valid demands): " + ", ".join(f"{k} {v}" for k, v in tally.statuses.items())
    )
    for kind in VIOLATIONS:
        print(f"  {kind:<22} {tally.counts[kind]}")
    print(
        f"  slowest call: {tally.worst_wall * 1e3:.2f} ms wall, {tally.worst_cpu * 1e3:.2f} ms CPU"
    )
    for (kind, _cat), example in sorted(tally.examples.items())[:12]:
        print(f"    e.g. {kind}: {example}")


def thread_subprocess(name: str, calls: int, seed: int) -> dict[str, Any]:
    """Run :func:`check_threads` in a child process; a crash is reported as such."""
    proc = subprocess.run(
        [
            sys.executable,
            __file__,
            "--threads-worker",
            name,
            "--thread-calls",
            str(calls),
            "--seed",
            str(seed),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or [""])[-1]
        return {"crashed": f"exit code {proc.returncode} {tail[:200]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--per-allocator", type=int, default=1_000_000)
    p.add_argument("--allocators", default=",".join(ta.available_allocators()))
    p.add_argument("--thread-calls", type=int, default=20_000)
    p.add_argument("--pickle-calls", type=int, default=2_000)
    p.add_argument("--limit-calls", type=int, default=5_000)
    p.add_argument(
        "--limits-full", action="store_true", help="10^5 threaded calls in the limits races"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="10^4 calls per allocator")
    p.add_argument(
        "--sim",
        action="store_true",
        help="run the simulator's corpus instead (benchmarks/stress_sim.py; its options follow)",
    )
    p.add_argument("--threads-worker", help=argparse.SUPPRESS)
    args, rest = p.parse_known_args(argv)
    if args.sim:  # the simulator's corpus: bad scenarios, counts, outputs, schedulers
        sys.path.insert(0, str(Path(__file__).parent))
        import stress_sim

        return stress_sim.main(rest)
    if rest:
        p.error(f"unrecognized arguments: {' '.join(rest)}")
    if args.threads_worker:
        warnings.simplefilter("ignore")  # warnings are counted by the fuzzing run
        print(json.dumps(check_threads(args.threads_worker, args.thread_calls, args.seed)))
        return 0
    if args.quick:
        args.per_allocator, args.thread_calls, args.pickle_calls = 10_000, 2_000, 500
    names = args.allocators.split(",")
    geos = {k: Geometry.of(v) for k, v in layouts().items()}
    # a control loop freezes what it built at start-up, so that a collection of those
    # objects is not charged to one call (a full collection here costs ~30 ms)
    gc.collect()
    gc.freeze()
    print(
        f"stress: {args.per_allocator} fuzzed calls per allocator over {len(geos)} layouts "
        f"({', '.join(geos)}), seed {args.seed}"
    )
    bad = False
    for name in names:
        t0 = time.perf_counter()
        tally = fuzz(name, args.per_allocator, args.seed, geos)
        print_tally(name, tally, time.perf_counter() - t0)
        if name in CLAIM_LIMITS:
            strict = [k for k in VIOLATIONS if k != "over 10 ms (wall)"]
            bad |= any(tally.counts[k] for k in strict)
        else:
            bad |= any(tally.counts[k] for k in VIOLATIONS[2:6] if k != "no answer")
            bad |= bool(tally.counts["lying status"])
    print("\nthreads (4 threads sharing one allocator vs a serial run):")
    for name in names:
        res = thread_subprocess(name, args.thread_calls, args.seed)
        print(f"  {name}: {res}")
        bad |= bool(res.get("crashed") or res.get("differ") or res.get("exceptions"))
    print("\npickle round trip and deep copy (same answers as the original):")
    for name in names:
        res = check_pickle(name, args.pickle_calls, args.seed)
        print(f"  {name}: {res}")
        bad |= bool(res["differ"] or res["errors"])
    sys.path.insert(0, str(Path(__file__).parent))
    import stress_limits

    print()
    limit_args = ["--full"] if args.limits_full else ["--calls", str(args.limit_calls)]
    bad |= stress_limits.main(limit_args) != 0
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

"""FlightAllocator's allocator interface, export_c, the export-c command and the compiler."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from flight_cases import demands, layout, needs_cc, random_limits

import thrustalloc as ta
from thrustalloc.allocators.batch import AllocationBatch
from thrustalloc.cli import main
from thrustalloc.errors import ConfigError, DemandError, OptionError
from thrustalloc.flight import CompilerNotFound, FlightAllocator, find_compiler
from thrustalloc.flight.generate import ITERATION_BOUND

pytestmark = needs_cc


@pytest.fixture(scope="module")
def paper16():
    return ta.load_config("paper16")


def test_allocate_answers_as_the_allocator_interface(paper16):
    fa = FlightAllocator(paper16)
    a = fa.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    assert isinstance(a, ta.Allocation)
    assert a.status is ta.Status.OPTIMAL and a.allocator == "lp" and a.backend == "flight"
    assert 0 <= a.iterations <= fa.max_iterations == ITERATION_BOUND[0] * 29 + ITERATION_BOUND[1]
    assert np.abs(a.residual).max() < 1e-12
    s = fa.allocate([0, 0, 0, 1.0, 0, 0])
    assert s.status is ta.Status.SATURATED
    assert s.message.startswith("demand outside the attainable set: weighted L1 wrench error")
    h = fa.allocate([0, 0, 0, 1e9, 0, 0])
    assert h.status is ta.Status.SATURATED and "far outside" in h.message
    assert fa.state_bytes > 0 and "16 thrusters" in repr(fa)


def test_allocate_batch_is_allocate_in_turn(paper16):
    rng = np.random.default_rng(3)
    W, _ = demands(paper16, 300, rng)
    one, many = FlightAllocator(paper16), FlightAllocator(paper16)
    batch = many.allocate_batch(W)
    assert isinstance(batch, AllocationBatch) and len(batch) == 300
    for i, w in enumerate(W):
        a = one.allocate(w)
        assert batch.status[i] == a.status.value
        assert np.array_equal(batch.thrusts[i], a.thrusts)
        assert batch.iterations[i] == a.iterations
    assert batch.counts()["optimal"] > 0 and batch.counts()["saturated"] > 0
    rows = many.allocate_many(W[:3])
    assert [r.status for r in rows] == [one.allocate(w).status for w in W[:3]]
    with pytest.raises(DemandError, match="row 2"):
        many.allocate_batch([[0] * 6, [np.nan] * 6])


def test_set_limits_as_the_library(paper16):
    fa, lp = FlightAllocator(paper16), ta.allocator("lp", paper16)
    for alloc in (fa, lp):
        alloc.set_limits(f_max={paper16.names[0]: 0.0, 3: 0.01})
        alloc.set_limits(f_min={"T16" if "T16" in paper16.names else 15: 0.02})
    assert np.array_equal(fa.limits[0], lp.limits[0])
    assert np.array_equal(fa.limits[1], lp.limits[1])
    w = paper16.D @ np.linspace(0.005, 0.03, 16)
    a, b = fa.allocate(w), lp.allocate(w)
    assert a.status is b.status and a.fuel == pytest.approx(b.fuel, rel=1e-12)
    assert a.thrusts[0] == 0.0 and a.thrusts[3] <= 0.01 * (1 + 1e-9)
    fa.reset_limits()
    assert np.array_equal(fa.limits[1], paper16.f_max)
    again, fresh = fa.allocate(w), FlightAllocator(paper16).allocate(w)
    assert again.status is fresh.status is ta.Status.OPTIMAL
    assert np.allclose(again.thrusts, fresh.thrusts, rtol=0, atol=1e-15)  # warm vs cold


@pytest.mark.parametrize(
    ("f_min", "f_max", "match"),
    [
        ({0: -0.01}, None, "negative"),
        (None, {0: 0.05}, "above its rated"),
        ({0: 0.03}, {0: 0.02}, "below f_min"),
        ({0: np.nan}, None, "finite"),
        (None, [0.01] * 3, "shape"),
        ({"nope": 0.0}, None, "nope"),
    ],
)
def test_bad_limits_raise_and_change_nothing(paper16, f_min, f_max, match):
    fa = FlightAllocator(paper16)
    fa.set_limits(f_max={1: 0.02})
    before = fa.limits
    with pytest.raises(OptionError, match=match):
        fa.set_limits(f_min, f_max)
    assert all(np.array_equal(x, y) for x, y in zip(before, fa.limits, strict=True))


def test_the_c_code_refuses_bad_limits_by_itself(paper16):
    fa = FlightAllocator(paper16)
    good = np.array(paper16.f_max)
    for j, bad in ((0, -1.0), (5, np.nan), (7, 1.0), (15, np.inf)):
        f_max = good.copy()
        f_max[j] = bad
        assert fa.set_limits_raw(None, f_max) == j + 1
        assert np.array_equal(fa.limits[1], good)
    assert fa.set_limits_raw(np.zeros(16), good * 0.5) == 0
    assert np.array_equal(fa.limits[1], good * 0.5)


def test_rate_limit_previous_command(paper16):
    fa = FlightAllocator(paper16, max_rate=0.01, dt=0.1)  # 1 mN a cycle
    w = paper16.D @ np.linspace(0.005, 0.03, 16)
    first = fa.allocate(w)
    assert first.status is ta.Status.OPTIMAL  # no window on the first call
    fa.set_previous(np.zeros(16))
    second = fa.allocate(w)
    assert second.status is ta.Status.SATURATED and second.thrusts.max() <= 0.001 * (1 + 1e-9)
    assert np.all(fa.f_max <= 0.001 + 1e-15)
    fa.set_previous(None)
    assert fa.allocate(w).status is ta.Status.OPTIMAL
    with pytest.raises(OptionError, match="16 finite thrusts"):
        fa.set_previous([0.0] * 3)
    with pytest.raises(OptionError, match="no rate limit"):
        FlightAllocator(paper16).set_previous(np.zeros(16))


def test_pickles_by_rebuilding_with_its_limits(paper16):
    rng = np.random.default_rng(9)
    fa = FlightAllocator(paper16, weights=np.linspace(1, 2, 16))
    lo, hi = random_limits(paper16, rng)
    fa.set_limits(lo, hi)
    copy = pickle.loads(pickle.dumps(fa))
    assert copy.options["weights"] == fa.options["weights"]
    assert all(np.array_equal(x, y) for x, y in zip(copy.limits, fa.limits, strict=True))
    W, _ = demands(paper16, 50, rng, lo, hi)
    fresh = FlightAllocator(paper16, weights=np.linspace(1, 2, 16))
    fresh.set_limits(lo, hi)
    for w in W:
        a, b = copy.allocate(w), fresh.allocate(w)
        assert a.status is b.status and np.array_equal(a.thrusts, b.thrusts)


def test_options_are_checked_by_the_library(paper16):
    with pytest.raises(OptionError, match="weights"):
        FlightAllocator(paper16, weights=[1.0, 2.0])
    with pytest.raises(OptionError, match="without dt"):
        FlightAllocator(paper16, max_rate=0.1)
    with pytest.raises(OptionError, match="prefix"):
        FlightAllocator(paper16, prefix="Not-C")
    flat = ta.ThrusterConfig(
        names=tuple(f"X{i}" for i in range(8)),
        positions=np.zeros((8, 3)),
        directions=np.tile([1.0, 0, 0], (8, 1)),
        f_max=1.0,
    )
    with pytest.raises(ConfigError, match="rank 1 < 6"):
        ta.export_c(flat, ".")


def test_export_c_writes_what_the_loader_compiles(paper16, tmp_path):
    src = ta.export_c(paper16, tmp_path / "out", "adcs", length=0.3)
    fa = FlightAllocator(paper16, length=0.3, prefix="adcs")
    assert src.header.read_text() == fa.header
    assert src.source.read_text() == fa.source
    assert src.n == 16 and src.prefix == "adcs"
    assert "length=0.3" in fa.header
    with pytest.raises(OptionError, match="does not exist"):
        ta.export_c(paper16, tmp_path / "no" / "such")
    with pytest.raises(OptionError, match="is a file"):
        ta.export_c(paper16, src.header)


def test_export_c_command(tmp_path, capsys):
    out = tmp_path / "c"
    code = main(
        [
            "export-c",
            "paper16",
            "--out",
            str(out),
            "--prefix",
            "adcs",
            "--dt",
            "0.1",
            "--max-rate",
            "0.05",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert f"wrote {out / 'adcs.h'} and {out / 'adcs.c'}" in printed
    assert "(16 thrusters)" in printed and "ADCS_MAX_ITERATIONS" in printed
    cfg = ta.load_config("paper16")
    want = ta.export_c(cfg, tmp_path, "adcs", max_rate=0.05, dt=0.1)
    assert (out / "adcs.c").read_text() == want.source.read_text()
    assert "#define ADCS_RATE_LIMIT 1" in (out / "adcs.h").read_text()


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--prefix", "9x"], "prefix '9x'"),
        (["--max-rate", "0.1"], "without dt"),
        (["--weights", "1,2"], "weights: expected 16"),
        (["--dt", "fast", "--max-rate", "1"], "--dt 'fast'"),
        (["--length", "-1"], "--length"),
    ],
)
def test_export_c_command_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, match):
    assert main(["export-c", "paper16", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("thrustalloc export-c: error: ") and match in err
    assert not list(tmp_path.iterdir())


def test_export_c_command_bad_layout_and_folder(tmp_path, capsys):
    assert main(["export-c", "no-such-layout", "--out", str(tmp_path)]) == 2
    assert "no-such-layout" in capsys.readouterr().err
    assert main(["export-c", "paper16", "--out", str(tmp_path / "a" / "b")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit, match=r"^2$") as exc:
        main(["export-c", "paper16"])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_no_compiler_is_a_clear_error(paper16, monkeypatch):
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CC", raising=False)
    assert find_compiler() is None
    with pytest.raises(CompilerNotFound, match="no C compiler found"):
        FlightAllocator(paper16, prefix="nocc")
    assert isinstance(CompilerNotFound("x"), ImportError)


def test_libraries_are_cached_per_source(paper16, tmp_path, monkeypatch):
    monkeypatch.setenv("THRUSTALLOC_FLIGHT_CACHE", str(tmp_path))
    first = FlightAllocator(paper16, prefix="cached")
    stamp = first.library.stat().st_mtime_ns
    second = FlightAllocator(paper16, prefix="cached")
    assert second.library == first.library and first.library.parent == tmp_path
    assert second.library.stat().st_mtime_ns == stamp
    other = FlightAllocator(paper16, prefix="cached", length=0.5)
    assert other.library != first.library
    # two allocators on one library keep their own state
    w = paper16.D @ np.linspace(0.005, 0.03, 16)
    first.set_limits(f_max={0: 0.0})
    assert second.limits[1][0] == paper16.f_max[0]
    assert first.allocate(w).thrusts[0] == 0.0


def test_random_layouts_load():
    cfg = layout("random28")
    fa = FlightAllocator(cfg)
    assert fa.state_bytes > FlightAllocator(ta.load_config("paper16")).state_bytes
    w = cfg.D @ (0.5 * (cfg.f_min + cfg.f_max))
    assert fa.allocate(w).status is ta.Status.OPTIMAL


def test_the_iteration_bound_ends_a_call_with_failed_and_f_min(paper16, monkeypatch):
    import thrustalloc.flight.generate as generate
    import thrustalloc.flight.loader as loader
    import thrustalloc.flight.render as render

    for module in (generate, loader, render):
        monkeypatch.setattr(module, "ITERATION_BOUND", (0, 2))
    fa = FlightAllocator(paper16, prefix="bounded")
    assert "#define BOUNDED_MAX_ITERATIONS (0 * (BOUNDED_N + 13) + 2)" in fa.header
    fa.set_limits(f_min={4: 0.01})
    results = [fa.allocate(w) for w in demands(paper16, 60, np.random.default_rng(1))[0]]
    failed = [a for a in results if a.status.value == "failed"]
    assert failed and all(a.iterations <= 2 for a in results)
    for a in failed:
        assert np.array_equal(a.thrusts, fa.f_min) and a.thrusts[4] == 0.01
        assert "within 2 pivots" in a.message

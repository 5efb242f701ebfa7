"""``compare`` (library) and ``thrustalloc compare`` (command line)."""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class
from thrustalloc.cli import main
from thrustalloc.cli.compare import RECORD_KEYS, TABLE_WIDTH
from thrustalloc.solvers import available_backends

ALL = ta.available_allocators()


@pytest.fixture(scope="module")
def result(paper16, table1) -> ta.Comparison:
    return ta.compare(paper16, table1)


def _independent_cdop(config: ta.ThrusterConfig, active) -> float:
    cols = config.D[:, list(active)]
    return float(np.sqrt(np.trace(cols @ cols.T)))


# ---------------------------------------------------------------------- library
def test_one_record_per_allocator_and_demand(result, table1):
    assert result.allocators == tuple(ALL)
    assert len(result.records) == len(ALL) * len(table1)
    expected = [(d, a) for d in table1.names for a in ALL]
    assert [(r.demand, r.allocator) for r in result.records] == expected
    assert [s.allocator for s in result.summaries] == ALL


def test_record_fields_recomputed_from_thrusts(result, paper16, table1):
    for r in result.records:
        if r.allocation is None:
            continue
        f = r.thrusts
        c = table1.wrenches[table1.names.index(r.demand)]
        np.testing.assert_array_equal(r.requested, c)
        assert r.fuel == pytest.approx(float(np.sum(f)), abs=1e-15)
        assert r.thrust_min == f.min() and r.thrust_max == f.max()
        active = tuple(int(i) for i in np.flatnonzero(np.abs(f) > 1e-6 * paper16.f_max))
        assert r.active == active and r.n_active == len(active)
        assert r.cdop == pytest.approx(_independent_cdop(paper16, active), rel=1e-12)
        resid = paper16.D @ f - c
        assert r.residual_torque == pytest.approx(np.linalg.norm(resid[:3]), abs=1e-15)
        assert r.residual_force == pytest.approx(np.linalg.norm(resid[3:]), abs=1e-15)
        assert r.solve_time_us > 0
        np.testing.assert_array_equal(r.f_min, paper16.f_min)
        np.testing.assert_array_equal(r.f_max, paper16.f_max)
        slack = 1e-9 * paper16.f_max
        inside = bool(np.all((f >= paper16.f_min - slack) & (f <= paper16.f_max + slack)))
        if r.valid:
            assert inside, (r.demand, r.allocator)
        if not inside:
            assert not r.valid


def test_pinv_records_are_the_pseudo_inverse(result, paper16, table1):
    P = np.linalg.pinv(paper16.D)
    for name, c in table1:
        r = result.record(name, "pinv")
        np.testing.assert_allclose(r.thrusts, P @ c, atol=1e-15)
        # every Table 1 demand makes the pseudo-inverse command negative thrust
        assert (P @ c).min() < 0
        assert r.status is ta.Status.OUT_OF_LIMITS and not r.valid


def test_summary(result):
    for s in result.summaries:
        recs = result.by_allocator(s.allocator)
        valid = [r for r in recs if r.valid]
        assert s.demands == len(recs) and s.valid == len(valid)
        if valid:
            assert s.fuel == pytest.approx(sum(r.fuel for r in valid))
            assert s.worst_residual_torque == max(r.residual_torque for r in valid)
            assert s.worst_residual_force == max(r.residual_force for r in valid)
        else:
            assert math.isnan(s.fuel) and math.isnan(s.worst_residual_force)
        assert s.median_time_us == statistics.median(r.solve_time_us for r in recs)
    assert result.summary("pinv").valid == 0


def test_lp_fuel_matches_scipy_linprog(result, paper16, table1):
    """Cross-check: optimal lp answers have scipy HiGHS's minimum fuel, and no valid
    answer of any allocator that meets the demand uses less."""
    for name, c in table1:
        res = linprog(
            np.ones(paper16.n),
            A_eq=paper16.D,
            b_eq=c,
            bounds=list(zip(paper16.f_min, paper16.f_max)),
            method="highs",
        )
        r = result.record(name, "lp")
        if res.status == 0:
            assert r.status is ta.Status.OPTIMAL
            assert r.fuel == pytest.approx(res.fun, rel=1e-7)
            for other in result.by_demand(name):
                if other.status is ta.Status.OPTIMAL:
                    assert other.fuel >= res.fun - 1e-6
        else:
            assert r.status is not ta.Status.OPTIMAL


def test_allocators_built_once_and_called_per_demand(monkeypatch, paper16, table1):
    cls = get_allocator_class("pinv")
    calls = {"init": 0, "allocate": 0}
    init, allocate = cls.__init__, cls._allocate

    def counting_init(self, *args, **kwargs):
        calls["init"] += 1
        init(self, *args, **kwargs)

    def counting_allocate(self, wrench):
        calls["allocate"] += 1
        return allocate(self, wrench)

    counting_init.__wrapped__ = init  # keep the signature for option_names()
    monkeypatch.setattr(cls, "__init__", counting_init)
    monkeypatch.setattr(cls, "_allocate", counting_allocate)
    ta.compare(paper16, table1, allocators=["pinv"])
    assert calls == {"init": 1, "allocate": len(table1)}


def test_backend_applies_to_allocators_that_take_one(paper16, table1):
    backend = next((b for b in ("highs", "clarabel") if b in available_backends()), None)
    if backend is None:
        pytest.skip("neither highs nor clarabel is installed")
    res = ta.compare(paper16, table1, backend=backend)
    for name in ALL:
        takes = "backend" in get_allocator_class(name).option_names()
        for r in res.by_allocator(name):
            if takes and r.allocation is not None:
                assert r.backend == backend, name
            if not takes and name != "onoff":  # onoff names the solver that answered
                assert r.backend == "", name
    assert res.summary("pinv").backend == ""


def test_unknown_allocator_names_the_registered_ones(paper16, table1):
    with pytest.raises(ta.OptionError, match="unknown allocator 'nope'") as exc:
        ta.compare(paper16, table1, allocators=["pinv", "nope"])
    for name in ALL:
        assert name in str(exc.value)


def test_unknown_backend_names_the_known_ones(paper16, table1):
    with pytest.raises(ta.BackendNotFound, match="unknown solver backend 'nope'") as exc:
        ta.compare(paper16, table1, allocators=["pinv"], backend="nope")
    assert "highs" in str(exc.value)


def test_option_mistakes(paper16, table1):
    with pytest.raises(ta.OptionError, match="'lpx', which is not compared"):
        ta.compare(paper16, table1, allocators=["pinv"], options={"lpx": {}})
    with pytest.raises(TypeError, match="pinv: unknown option 'subsett'; its options are: subset"):
        ta.compare(paper16, table1, allocators=["pinv"], options={"pinv": {"subsett": [0]}})
    with pytest.raises(ta.OptionError, match="given twice"):
        ta.compare(paper16, table1, allocators=["pinv", "pinv"])
    with pytest.raises(ta.OptionError, match="no allocator given"):
        ta.compare(paper16, table1, allocators=[])


def test_options_reach_the_allocator(paper16, table1):
    res = ta.compare(paper16, table1, allocators=["pinv"], options={"pinv": {"subset_size": 7}})
    sub = ta.smallest_cdop_subset(paper16, 7)
    P = np.linalg.pinv(paper16.D[:, sub])
    for name, c in table1:
        r = res.record(name, "pinv")
        np.testing.assert_allclose(r.thrusts[sub], P @ c, atol=1e-15)
        assert set(r.active) <= set(sub.tolist())


def test_an_allocator_that_cannot_be_built_is_recorded_failed(paper16, table1):
    with pytest.raises(ta.ThrustAllocError, match="no subset of 3 thrusters") as built:
        ta.allocator("pinv", paper16, subset_size=3)  # no 3 thrusters have rank 6
    res = ta.compare(paper16, table1, options={"pinv": {"subset_size": 3}})
    for r in res.by_allocator("pinv"):
        assert r.status is ta.Status.FAILED and r.allocation is None
        assert str(built.value) in r.message
        assert np.isnan(r.thrusts).all() and r.active == ()
    summary = res.summary("pinv")
    assert summary.valid == 0 and any(str(built.value) in n for n in summary.notes)
    # the others are still compared
    for name in ALL:
        if name != "pinv":
            assert all(r.allocation is not None for r in res.by_allocator(name))


def test_build_warnings_are_kept_in_notes(paper16, table1):
    """pinv on 5 thrusters (rank < 6) warns while building; the note keeps it."""
    with pytest.warns(UserWarning, match="rank"):
        ta.allocator("pinv", paper16, subset=[0, 1, 2, 3, 8])
    res = ta.compare(
        paper16, table1, allocators=["pinv"], options={"pinv": {"subset": [0, 1, 2, 3, 8]}}
    )
    assert any("rank" in n for n in res.summary("pinv").notes)


def test_demands_as_array(paper16, table1):
    res = ta.compare(paper16, table1.wrenches, allocators=["pinv"])
    assert res.demands.names == tuple(f"demand{i + 1}" for i in range(len(table1)))


def test_failures_give_full_layout_records(paper16, table1):
    res = ta.compare(paper16, table1, failed=["T1"], stuck={"T3": 0.02})
    assert res.failures.any
    for r in res.records:
        if r.allocation is None:
            continue
        assert r.thrusts.shape == (paper16.n,)
        assert r.thrusts[0] == 0.0 and r.thrusts[2] == 0.02
        alone = ta.failed_allocator(r.allocator, paper16, ["T1"], {"T3": 0.02}).allocate(
            r.requested
        )
        # the same problem: same status, fuel and achieved wrench (a fuel minimum need
        # not be unique, and a warm-started solver may return another optimal vertex)
        assert alone.status is r.status
        assert alone.fuel == pytest.approx(r.fuel, abs=1e-9)
        np.testing.assert_allclose(alone.achieved, paper16.D @ r.thrusts, atol=1e-9)


def test_record_lookup_errors(result):
    with pytest.raises(ta.OptionError, match="no record for demand 'x'"):
        result.record("x", "pinv")
    with pytest.raises(ta.OptionError, match="'x' was not compared"):
        result.summary("x")


# ---------------------------------------------------------------------- command line
def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["compare", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_table_fits_80_columns_and_marks_invalid_answers(capsys, result):
    code, out, _ = _run(capsys)
    assert code == 0
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= TABLE_WIDTH
    for name in ALL:
        assert any(line.startswith(("!" + name + " ", " " + name + " ")) for line in lines)
    for d in result.demands.names:
        assert any(line.startswith(d + ": C = [") for line in lines)
    marked = [line for line in lines if line.startswith("!") and not line.startswith("! not")]
    assert len(marked) == sum(not r.valid for r in result.records)
    assert any(line.startswith("! not executable") for line in lines)
    assert "summary over 5 demands" in out
    assert "paper16: 16 thrusters, thrust limits 0 to 0.04 N" in out


def test_table_of_a_long_backend_still_fits(capsys):
    if "cvxpy:CLARABEL" not in available_backends():
        pytest.skip("cvxpy:CLARABEL is not installed")
    code, out, _ = _run(capsys, "--backend", "cvxpy:CLARABEL", "--demands", "paper-table1")
    assert code == 0
    assert max(len(line) for line in out.splitlines()) <= TABLE_WIDTH


def test_json_records(capsys, result):
    code, out, _ = _run(capsys, "--format", "json")
    assert code == 0
    records = json.loads(out)
    assert len(records) == len(result.records)
    for rec, r in zip(records, result.records):
        assert tuple(rec) == RECORD_KEYS
        assert (rec["demand"], rec["allocator"], rec["status"]) == (
            r.demand,
            r.allocator,
            r.status.value,
        )
        np.testing.assert_allclose(rec["thrusts"], r.thrusts, atol=1e-12)
        assert rec["active"] == list(r.active)
        assert rec["cdop"] == pytest.approx(r.cdop)
        assert rec["fuel"] == pytest.approx(r.fuel, abs=1e-12)


def test_csv_same_columns(capsys, tmp_path):
    code, _, _ = _run(capsys, "--format", "csv", "--output", str(tmp_path / "c.csv"))
    assert code == 0
    rows = list(csv.DictReader(io.StringIO((tmp_path / "c.csv").read_text())))
    code, out, _ = _run(capsys, "--format", "json")
    records = json.loads(out)
    assert tuple(rows[0]) == RECORD_KEYS and len(rows) == len(records)
    for row, rec in zip(rows, records):
        assert [float(v) for v in row["thrusts"].split()] == pytest.approx(rec["thrusts"])
        assert [int(v) for v in row["active"].split()] == rec["active"]
        assert row["status"] == rec["status"] and row["demand"] == rec["demand"]


def test_cli_failures(capsys):
    code, out, _ = _run(capsys, "--format", "json", "--failed", "T1,T2", "--stuck", "T3=0.01")
    assert code == 0
    for rec in json.loads(out):
        if rec["thrusts"] is not None:
            assert rec["thrusts"][0] == 0 and rec["thrusts"][1] == 0
            assert rec["thrusts"][2] == 0.01
    code, out, _ = _run(capsys, "--failed", "T1", "--stuck", "T3=0.01", "T4=0")
    assert code == 0 and "failed off: T1; stuck on: T3 at 0.01 N, T4 at 0 N" in out
    assert max(len(line) for line in out.splitlines()) <= TABLE_WIDTH


def _write(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("name,Tx,Ty,Tz,Fx,Fy\nd1,0,0,0,0,0\n", "missing column 'Fz'"),
        ("name,Tx,Ty,Tz,Fx,Fy,Fz,Gz\nd1,0,0,0,0,0,0,0\n", "unknown column 'Gz'"),
        ("name,Tx,Ty,Tz,Fx,Fy,Fz\nd1,0,0,abc,0,0,0\n", "row 2: column 'Tz': expected a number"),
        ("name,Tx,Ty,Tz,Fx,Fy,Fz\nd1,0,0,0,nan,0,0\n", "row 2: column 'Fx': must be a finite"),
    ],
    ids=["missing", "extra", "non-numeric", "nan"],
)
def test_bad_demand_file(capsys, tmp_path, text, expected):
    path = _write(tmp_path, "bad.csv", text)
    code, out, err = _run(capsys, "--demands", path)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert path in err and expected in err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--allocators", "pinv,nope"], "unknown allocator 'nope'; available: " + ", ".join(ALL)),
        (["--backend", "nope"], "unknown solver backend 'nope'; known backends: "),
        (["--stuck", "T3"], "expected NAME=THRUST"),
        (["--stuck", "T3=0.5"], "'T3': thrust 0.5 N is outside its range [0, f_max = 0.04] N"),
        (["--failed", "T1,,T2"], "empty thruster name"),
        (["--failed", "T1", "--stuck", "T1=0.01"], "both failed off and stuck on"),
        (["--allocators", "pinv,"], "empty name"),
    ],
)
def test_bad_options_exit_2_with_one_line(capsys, argv, expected):
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert expected in err


def test_plot_file(capsys, tmp_path):
    target = tmp_path / "thrusts.png"
    code, _, _ = _run(capsys, "--allocators", "pinv", "--plot", str(target))
    assert code == 0
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_unknown_extension_exit_2_before_running(capsys, tmp_path):
    target = tmp_path / "thrusts.jpg"
    code, out, err = _run(capsys, "--plot", str(target))
    assert code == 2 and out == "" and not target.exists()
    assert "unknown extension '.jpg'; use one of .png, .svg, .pdf" in err


def test_python_dash_m(tmp_path):
    """``python -m thrustalloc compare`` is the same command; its stdout is clean JSON."""
    proc = subprocess.run(
        [sys.executable, "-m", "thrustalloc", "compare", "--format", "json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    records = json.loads(proc.stdout)
    assert {r["allocator"] for r in records} == set(ALL)
    proc = subprocess.run(
        [sys.executable, "-m", "thrustalloc", "compare", "--allocators", "nope"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and "unknown allocator 'nope'" in proc.stderr

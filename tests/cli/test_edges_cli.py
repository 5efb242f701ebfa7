"""Command-line edges: output paths, inputs never overwritten, negative values, wording."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import check as check_cli
from thrustalloc.cli import main
from thrustalloc.cli.check import format_table as check_table
from thrustalloc.cli.compare import TABLE_WIDTH, format_table, records_for_export

COMMANDS = ("compare", "cdop", "check", "montecarlo")
FAST = {
    "compare": ["--allocators", "lp"],
    "cdop": ["--sizes", "7"],
    "check": [],
    "montecarlo": ["--allocators", "lp", "--samples", "50"],
}
PLOTTING = ("compare", "montecarlo")
FIGURES = ("compare", "cdop", "montecarlo")  # commands with --plot
FLAGS = [(c, "--output") for c in COMMANDS] + [(c, "--plot") for c in FIGURES]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def refuse_work(monkeypatch):
    """Loading a layout is the first piece of work: make it fail loudly."""

    def boom(*_a, **_k):
        raise AssertionError("work started before the arguments were checked")

    for mod in COMMANDS:
        monkeypatch.setattr(f"thrustalloc.cli.{mod}.load_config", boom)


def one_line_exit_2(code, out, err, *fragments):
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])


# ---------------------------------------------------------------------- output paths
@pytest.mark.parametrize("command, flag", FLAGS)
def test_output_into_missing_folder_stops_before_any_work(
    capsys, monkeypatch, tmp_path, command, flag
):
    refuse_work(monkeypatch)
    target = tmp_path / "no" / "such" / ("out.png" if flag == "--plot" else "out.txt")
    code, out, err = run(capsys, command, *FAST[command], flag, target)
    one_line_exit_2(code, out, err, flag, "does not exist")
    assert not target.parent.exists()


@pytest.mark.parametrize("command, flag", FLAGS)
def test_output_onto_a_directory_stops_before_any_work(
    capsys, monkeypatch, tmp_path, command, flag
):
    refuse_work(monkeypatch)
    target = tmp_path / "folder.png"
    target.mkdir()
    for given in (target, str(tmp_path) + "/"):
        code, out, err = run(capsys, command, *FAST[command], flag, given)
        one_line_exit_2(code, out, err, flag, "is a directory")


@pytest.mark.parametrize("command", FIGURES)
def test_plot_with_unknown_extension_stops_before_any_work(capsys, monkeypatch, tmp_path, command):
    refuse_work(monkeypatch)
    code, out, err = run(capsys, command, *FAST[command], "--plot", tmp_path / "fig.jpeg")
    one_line_exit_2(code, out, err, "--plot", ".jpeg", ".png")


@pytest.mark.parametrize("command", FIGURES)
def test_output_and_plot_on_the_same_file(capsys, monkeypatch, tmp_path, command):
    refuse_work(monkeypatch)
    f = tmp_path / "x.png"
    code, out, err = run(capsys, command, *FAST[command], "--output", f, "--plot", f)
    one_line_exit_2(code, out, err, "--output and --plot")


def test_output_into_a_file_used_as_folder(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, out, err = run(capsys, "cdop", "--output", blocker / "out.txt")
    one_line_exit_2(code, out, err, "is not a folder")


def test_write_failure_after_the_check_is_one_line(capsys, monkeypatch, tmp_path):
    def full(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("pathlib.Path.write_text", full)  # how most commands write
    monkeypatch.setattr("os.replace", full)  # how cdop puts its finished file in place
    for argv in (("cdop", "--sizes", "7"), ("check",)):
        code, out, err = run(capsys, *argv, "--output", tmp_path / "t.txt")
        one_line_exit_2(code, out, err, "No space left on device")
    assert not list(tmp_path.iterdir())  # no partial file left behind


# ---------------------------------------------------------------------- inputs kept
@pytest.mark.parametrize("command", COMMANDS)
def test_output_onto_the_input_layout_is_refused_and_the_layout_kept(
    capsys, tmp_path, paper16, command
):
    layout = ta.save_config(paper16, tmp_path / "layout.toml")
    before = layout.read_bytes()
    for given in (layout, tmp_path / "." / "layout.toml"):
        code, out, err = run(capsys, command, layout, *FAST[command], "--output", given)
        one_line_exit_2(code, out, err, "input file", "overwrite")
    assert layout.read_bytes() == before


@pytest.mark.parametrize("command", PLOTTING)
@pytest.mark.parametrize("flag", ["--output", "--plot"])
def test_output_onto_the_demand_file_is_refused(capsys, tmp_path, table1, command, flag):
    demands = ta.save_demands(table1, tmp_path / "d.csv")
    before = demands.read_bytes()
    if flag == "--plot":  # a figure name with the demand file's name but a figure suffix
        demands_png = tmp_path / "d.png"
        demands_png.write_bytes(b"keep")
        code, out, err = run(
            capsys,
            command,
            "--demands",
            demands,
            *FAST[command],
            flag,
            demands_png,
            "--output",
            demands_png,
        )
        one_line_exit_2(code, out, err, "both name")
        return
    code, out, err = run(capsys, command, "--demands", demands, *FAST[command], flag, demands)
    one_line_exit_2(code, out, err, "input file")
    assert demands.read_bytes() == before


def test_output_named_like_a_builtin_is_not_an_input(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "cdop", "--sizes", "7", "--output", "paper16")
    assert code == 0, err
    assert (tmp_path / "paper16").read_text().startswith("paper16 (16 thrusters)")


def test_output_dash_is_standard_output(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = run(capsys, "cdop", "--sizes", "7", "--output", "-", "--format", "csv")
    assert code == 0 and out.startswith("size,subsets,rank6,spanning")
    assert not (tmp_path / "-").exists()
    code, out, err = run(capsys, "compare", "--allocators", "lp", "--plot", "-")
    one_line_exit_2(code, out, err, "--plot", "extension")


def test_output_to_a_new_file_still_works(capsys, tmp_path, paper16):
    layout = ta.save_config(paper16, tmp_path / "layout.toml")
    code, out, _ = run(
        capsys, "check", layout, "--format", "json", "--output", tmp_path / "r.json"
    )
    assert code == 0 and out == ""
    assert json.loads((tmp_path / "r.json").read_text())["rank"] == 6


# ---------------------------------------------------------------------- negative values
@pytest.mark.parametrize(
    "offsets, expected",
    [
        ("-0.2:0.2:5", [-0.2, -0.1, 0.0, 0.1, 0.2]),
        ("-.1,0,.1", [-0.1, 0.0, 0.1]),
        ("-1e-2:-5e-3:2", [-0.01, -0.005]),
    ],
)
def test_negative_com_offsets_parse_without_equals(capsys, offsets, expected):
    code, out, err = run(
        capsys, "check", "--com-sweep", "z", "--com-offsets", offsets, "--format", "json"
    )
    assert code == 0, err
    sweep = json.loads(out)["com_sweep"]
    np.testing.assert_allclose([p["offset"] for p in sweep], expected, atol=1e-15)
    if offsets == "-0.2:0.2:5":  # the same with '=' gives the same answer
        code, out2, _ = run(
            capsys, "check", "--com-sweep", "z", f"--com-offsets={offsets}", "--format", "json"
        )
        assert json.loads(out2)["com_sweep"] == sweep


def test_negative_values_reach_the_range_checks(capsys):
    code, out, err = run(capsys, "montecarlo", "--sigma", "-1")
    one_line_exit_2(code, out, err, "--sigma", ">= 0")
    code, out, err = run(capsys, "check", "--length", "-0.3")
    one_line_exit_2(code, out, err, "--length", "positive")


def test_unknown_options_are_still_refused(capsys):
    with pytest.raises(SystemExit, match=r"^2$") as info:  # argparse's usage error
        main(["check", "--com-offset-typo", "1"])
    assert info.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


# ---------------------------------------------------------------------- wording
def test_unknown_allocator_has_one_wording_with_the_valid_names(capsys, paper16, table1):
    valid = ", ".join(ta.available_allocators())
    expected = f"unknown allocator 'foo'; available: {valid}"
    for command in ("compare", "montecarlo"):
        code, out, err = run(capsys, command, "--allocators", "lp,foo")
        one_line_exit_2(code, out, err, f"--allocators: {expected}")
    with pytest.raises(ta.OptionError, match=re.escape(expected)) as info:
        ta.compare(paper16, table1, allocators=["foo"])
    assert str(info.value) == expected
    with pytest.raises(ta.OptionError, match=re.escape(expected)) as info:
        ta.allocator("foo", paper16)
    assert str(info.value) == expected


@pytest.mark.parametrize("command", PLOTTING)
def test_empty_or_repeated_allocator_names(capsys, command):
    code, out, err = run(capsys, command, "--allocators", "lp,,qp")
    one_line_exit_2(code, out, err, "empty name", "available:")
    code, out, err = run(capsys, command, "--allocators", "lp,lp")
    one_line_exit_2(code, out, err, "'lp' given twice")


# ---------------------------------------------------------------------- compare table
@pytest.fixture(scope="module")
def comparison(paper16, table1):
    return ta.compare(paper16, table1)


def _with_times(result, us):
    recs = tuple(dataclasses.replace(r, solve_time_us=us) for r in result.records)
    sums = tuple(dataclasses.replace(s, median_time_us=us) for s in result.summaries)
    return dataclasses.replace(result, records=recs, summaries=sums)


def test_compare_table_layout_does_not_depend_on_timing(comparison):
    tables = [
        format_table(_with_times(comparison, us), "paper16", "paper-table1").splitlines()
        for us in (0.5, 42.0, 9999.0, 123456.0, 7.7e8)
    ]
    for lines in tables:
        assert [len(x) for x in lines] == [len(x) for x in tables[0]]
        assert max(len(x) for x in lines) <= TABLE_WIDTH
        assert "~" not in "\n".join(lines)
        for name in ta.available_allocators():
            rows = [x for x in lines if x[1:].startswith(name + " ")]
            assert len(rows) == len(comparison.demands), name


def test_compare_table_never_cuts_long_backend_names(capsys):
    code, out, _ = run(capsys, "compare", "--backend", "cvxpy:CLARABEL", "--allocators", "lp,qp")
    assert code == 0
    assert max(len(x) for x in out.splitlines()) <= TABLE_WIDTH
    assert "~" not in out
    summary = out[out.index("summary over") :]
    assert re.search(r"^lp\s+cvxpy:CLARABEL\s", summary, re.M)
    assert "backends: in the summary below" in out


# ---------------------------------------------------------------------- not executable
@pytest.fixture(scope="module")
def with_failures(paper16, table1):
    return ta.compare(paper16, table1, failed=["T1"], stuck={"T3": 0.02})


def test_failed_answers_show_no_numbers_in_the_table(with_failures):
    failed = [r for r in with_failures.records if r.status is ta.Status.FAILED]
    assert failed, "this case should make nullspace fail"
    assert any(r.allocation is not None for r in failed)  # thrusts were left in it
    lines = format_table(with_failures).splitlines()
    for r in failed:
        rows = [x for x in lines if x.startswith(f"!{r.allocator} ")]
        assert rows
        for row in rows:
            cells = row.split()
            assert cells[2] == "failed"
            # fuel, min F, max F, act, CDOP, |dT|, |dF| are dashes; only the time is a number
            assert cells[3:-1] == ["-"] * 7, row
    assert "no numbers shown" in "\n".join(lines)


def test_failed_answers_are_null_in_json(with_failures):
    rows = records_for_export(with_failures)
    failed = [x for x in rows if x["status"] == "failed"]
    assert failed
    for x in failed:
        for key in ("thrusts", "fuel", "residual_torque", "residual_force", "active", "cdop"):
            assert x[key] is None, key
    ok = [x for x in rows if x["status"] == "optimal"]
    assert ok and all(min(x["thrusts"]) >= -ta.LIMIT_RTOL * 0.04 for x in ok)


# ---------------------------------------------------------------------- montecarlo table
@pytest.mark.parametrize(
    "args, fragments",
    [
        ((), ["additive", "σ = 0.001 N", "active thrusters"]),
        (("--sigma", "0.0025"), ["additive", "σ = 0.0025 N"]),
        (("--error", "proportional", "--sigma", "0.03"), ["proportional", "σ = 0.03"]),
        (("--error", "direction", "--angle", "1.5"), ["direction", "1.5 degrees"]),
    ],
)
def test_montecarlo_table_states_its_error_model(capsys, args, fragments):
    code, out, err = run(capsys, "montecarlo", "--allocators", "lp", "--samples", "40", *args)
    assert code == 0, err
    head = out[: out.index("allocator ")]
    for frag in fragments:
        assert frag in head
    assert "40 samples per run, seed 0" in head


# ---------------------------------------------------------------------- failure pairs
def test_failure_pairs_read_back_whatever_the_names(paper16):
    names = [f"X+{i}" if i % 2 else f"arm {i} (z)" for i in range(paper16.n)]
    cfg = ta.ThrusterConfig(
        names, paper16.positions, paper16.directions, f_max=paper16.f_max, com=paper16.com
    )
    report = ta.check_layout(cfg)
    text = check_table(report, "renamed")
    line = next(x for x in text.splitlines() if x.startswith("double failures NOT tolerated"))
    listed = line[len("double failures NOT tolerated") :].strip()
    pairs = re.findall(r"\(([^,]+), ([^,]+)\)", listed)
    expected = [tuple(p) for p in report.to_dict()["double_failures_not_tolerated"]]
    assert pairs == expected and len(pairs) == 24
    assert check_cli._names(["a", "b"]) == "a, b"


def test_thruster_names_cannot_contain_the_list_separator(paper16):
    with pytest.raises(ta.ConfigError, match="separates names"):
        ta.ThrusterConfig(["T1,T2"], [[0, 0.2, 0]], [[1, 0, 0]], f_max=0.04)


def test_stuck_name_may_contain_equals(paper16, capsys, tmp_path):
    names = [f"T={i}" for i in range(paper16.n)]
    cfg = ta.ThrusterConfig(names, paper16.positions, paper16.directions, f_max=0.04)
    path = ta.save_config(cfg, tmp_path / "eq.json")
    code, out, err = run(
        capsys, "compare", path, "--allocators", "lp", "--stuck", "T=3=0.02", "--format", "json"
    )
    assert code == 0, err
    assert all(r["thrusts"][3] == pytest.approx(0.02) for r in json.loads(out))


# ---------------------------------------------------------------------- explained, not empty
def test_montecarlo_subsets_too_small_to_span_are_explained(capsys):
    code, out, err = run(capsys, "montecarlo", "--subsets", "3")
    assert code == 0 and err == ""
    assert out.strip().splitlines() == [
        "no subset of 3 thrusters can have rank 6: D has 6 rows, so it takes at least 6 thrusters"
    ]
    code, out, err = run(capsys, "montecarlo", "--subsets", "3-5", "--format", "json")
    assert code == 0 and json.loads(out) == []
    assert "note: no subset of 3-5 thrusters can have rank 6" in err
    # a table with rows keeps them and notes the sizes that had none
    code, out, err = run(
        capsys, "montecarlo", "--subsets", "5-6", "--samples", "50", "--per-group", "1"
    )
    assert code == 0 and " 6 " in out
    assert err.strip() == (
        "thrustalloc montecarlo: note: no subset of 5 thrusters can have rank 6: D has 6 "
        "rows, so it takes at least 6 thrusters"
    )


def test_check_never_shows_a_negative_zero(capsys, tmp_path):
    # three thrusters along +x, +y, +z at the centre of mass: no torque and no
    # negative force at all, so every extreme but three is zero
    cfg = ta.ThrusterConfig(
        names=("A", "B", "C"), positions=np.zeros((3, 3)), directions=np.eye(3), f_max=1.0
    )
    layout = ta.save_config(cfg, tmp_path / "l3.toml")
    code, out, _ = run(capsys, "check", layout)
    assert code == 0
    table = out[out.index("axis  support") :].split("\n\n")[0]
    assert re.search(r"(?<![\w.])-0(?![\w.])", table) is None, table
    code, out, _ = run(capsys, "check", layout, "--format", "json")
    for axis in json.loads(out)["axis_extremes"]:
        for key in ("support", "pure"):
            v = axis[key]
            assert v is None or not (v == 0 and np.copysign(1, v) < 0), axis

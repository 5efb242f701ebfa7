"""``thrustalloc cdop`` and ``check``: bad input, empty results, streamed output."""

import csv
import io
import json

import pytest
from conftest import free_port

import thrustalloc.cli.cdop as cli_cdop
from thrustalloc.cli import main


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["cdop", "--sizes", "9-7"], "reversed; write 7-9"),
        (["cdop", "--sizes", "0-3"], "1..16"),
        (["cdop", "--sizes", "15-17"], "1..16"),
        (["cdop", "--sizes", "7-"], "expected sizes like"),
        (["cdop", "--chunk-size", "0"], "--chunk-size '0': expected a positive integer"),
        (["cdop", "--chunk-size", "1.5"], "positive integer"),
        (["cdop", "--scheduler", "lcoal"], "--scheduler 'lcoal'"),
        (["check", "--chunk-size", "-4"], "positive integer"),
        (["check", "--scheduler", "local:0"], "positive integer"),
    ],
)
def test_bad_options_one_line_exit_2(capsys, argv, fragment):
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], cap.err


@pytest.mark.parametrize("command", ["cdop", "check"])
def test_scheduler_that_does_not_answer_fails_before_any_work(capsys, monkeypatch, command):
    def no_work(*args, **kwargs):
        raise AssertionError("work started")

    monkeypatch.setattr("thrustalloc.sweeps._groups", no_work)
    monkeypatch.setattr("thrustalloc.analysis.report.facet_sweep", no_work)
    assert main([command, "--scheduler", f"tcp://127.0.0.1:{free_port()}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not answer" in err[0]


def test_sizes_without_rank_six_subsets_are_explained(capsys):
    assert main(["cdop", "--sizes", "3-5"]) == 0
    out = capsys.readouterr().out
    assert "no subset of 3-5 thrusters can have rank 6" in out and "thrusters  CDOP" not in out


def test_controllable_sizes_with_no_spanning_subset_are_explained(capsys):
    assert main(["cdop", "--controllable", "--sizes", "7"]) == 0
    out = capsys.readouterr().out
    assert "no subset of 7 thrusters positively spans R^6" in out


def test_sizes_partly_empty_keep_the_table_and_note_the_rest(capsys):
    assert main(["cdop", "--sizes", "5-6", "--format", "json"]) == 0
    cap = capsys.readouterr()
    rows = json.loads(cap.out)
    assert {r["size"] for r in rows} == {6}
    assert "note: no subset of 5 thrusters can have rank 6" in cap.err


@pytest.mark.parametrize("fmt", ["table", "csv", "json"])
def test_streamed_output_equals_the_buffered_output(capsys, monkeypatch, fmt):
    assert main(["cdop", "--sizes", "6-10", "--format", fmt]) == 0
    whole = capsys.readouterr().out
    monkeypatch.setattr(cli_cdop, "_BUFFERED", 3)
    assert main(["cdop", "--sizes", "6-10", "--format", fmt, "--chunk-size", "777"]) == 0
    streamed = capsys.readouterr().out
    if fmt == "json":
        assert json.loads(streamed) == json.loads(whole)
    elif fmt == "csv":
        assert list(csv.reader(io.StringIO(streamed))) == list(csv.reader(io.StringIO(whole)))
    else:  # same rows; columns may be wider (fixed in advance)
        assert [line.split() for line in streamed.splitlines()] == [
            line.split() for line in whole.splitlines()
        ]


def test_output_file_is_written_whole(tmp_path, capsys):
    target = tmp_path / "t2.csv"
    assert main(["cdop", "--format", "csv", "--output", str(target)]) == 0
    assert target.read_text().startswith("size,cdop,subsets\n7,2.742")
    assert [p.name for p in tmp_path.iterdir()] == ["t2.csv"]

"""``thrustalloc cdop`` and ``check``: bad input, empty results, streamed output."""

import json

import pytest
from conftest import free_port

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
        (["cdop", "--best", "-1"], "--best '-1': expected an integer >= 0"),
        (["cdop", "--bins", "0"], "--bins '0': expected a positive integer"),
        (["cdop", "--max-groups", "x"], "--max-groups 'x'"),
        (["cdop", "--all"], "--all: give the file"),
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

    monkeypatch.setattr("thrustalloc.cdop_sizes._summaries", no_work)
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
    sizes = json.loads(cap.out)["sizes"]
    assert [(s["size"], s["count"] > 0) for s in sizes] == [(5, False), (6, True)]
    assert "note: no subset of 5 thrusters can have rank 6" in cap.err
    assert main(["cdop", "--sizes", "5-6"]) == 0
    cap = capsys.readouterr()
    assert "thrusters    CDOP  subsets" in cap.out  # size 6's groups
    assert "note: no subset of 5 thrusters can have rank 6" in cap.err


def test_output_file_is_written_whole(tmp_path, capsys):
    target = tmp_path / "t2.csv"
    assert main(["cdop", "--format", "csv", "--csv-table", "groups", "--output", str(target)]) == 0
    assert target.read_text().startswith("size,cdop,subsets\n7,2.742")
    listing = tmp_path / "all.csv"
    argv = ["cdop", "--sizes", "7", "--all", "--format", "csv", "--output", str(listing)]
    assert main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().out.startswith("size,subsets")  # the summary on stdout
    assert [p.name for p in sorted(tmp_path.iterdir())] == ["all.csv", "t2.csv"]  # no .partial
    assert listing.read_text().count("\n") == 1 + 4096

"""``thrustalloc cdop``: the summary's formats, grouped table, streamed listing and plot."""

import csv
import io
import json
import re
import tracemalloc
from itertools import combinations
from unittest import mock

import numpy as np
import pytest
from conftest import random_layout

import thrustalloc as ta
import thrustalloc.spanning as spanning
from thrustalloc.cli import main
from thrustalloc.cli.cdop_output import CSV_TABLES, EPILOG
from thrustalloc.spanning import hyperplane_table, subset_positive_span


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_paper16_grouped_table_is_the_one_the_command_always_printed(capsys, paper16):
    out = run(capsys, "cdop")
    groups = ta.cdop_groups(paper16, [7, 8, 9])
    expected = ["thrusters    CDOP  subsets", "---------  ------  -------"] + [
        f"{g.size:>9}  {g.cdop:6.4f}  {g.subsets:>7}" for g in groups
    ]
    lines = out.splitlines()
    start = lines.index(expected[0])
    assert lines[start : start + len(expected)] == expected
    assert lines[start + len(expected) :] == []  # the last section


def test_max_groups_is_the_rule_for_the_grouped_table(capsys):
    doc = json.loads(run(capsys, "cdop", "--max-groups", "4", "--format", "json"))
    assert [s["distinct_groups"] for s in doc["sizes"]] == [4, 5, 6]
    assert [s["groups"] is not None for s in doc["sizes"]] == [True, False, False]
    out = run(capsys, "cdop", "--max-groups", "4")
    assert re.findall(r"^ +(\d) +\d\.\d{4} +\d+$", out, re.M) == ["7"] * 4
    assert "9 thrusters: subsets per CDOP bin" in out  # no groups: its histogram instead
    assert "7 thrusters: subsets per CDOP bin" not in out


def _keys(value, prefix=""):
    if isinstance(value, dict):
        for k, v in value.items():
            yield k
            yield from _keys(v)
    elif isinstance(value, list) and value:
        yield from _keys(value[0])


def test_every_json_key_and_csv_column_is_documented(capsys):
    text = " ".join(EPILOG.split())
    doc = json.loads(run(capsys, "cdop", "--format", "json", "--sizes", "8"))
    for key in set(_keys(doc)) - {"p5", "p25", "p50", "p75", "p95"}:
        assert f'"{key}"' in text, key
    assert "p5, p25, p50, p75, p95" in text
    for table, columns in CSV_TABLES.items():
        header = run(capsys, "cdop", "--format", "csv", "--csv-table", table).splitlines()[0]
        assert header == ",".join(columns)
        assert f"{table}: {header}" in text
    assert "size,cdop,spanning,thrusters" in text  # the listing's


def test_controllable_summary_and_table(capsys, paper16):
    out = run(capsys, "cdop", "--controllable", "--sizes", "8-9")
    assert "CDOP of the positively spanning subsets of each size" in out
    doc = json.loads(run(capsys, "cdop", "--controllable", "--sizes", "8", "--format", "json"))
    (size,) = doc["sizes"]
    assert doc["counted"] == "spanning" and size["count"] == size["spanning"] == 4
    assert all(b["spanning"] for b in size["best"])


# ---------------------------------------------------------------------- the listing
def brute_rows(cfg, sizes, controllable):
    """Counted subsets in index order: rank by SVD, span by the numpy loop of the test."""
    table = hyperplane_table(cfg)
    rows = []
    for k in sizes:
        subsets = np.array(list(combinations(range(cfg.n), k)), dtype=np.intp)
        stack = np.moveaxis(cfg.D[:, subsets], 1, 0)
        full = np.linalg.matrix_rank(stack) == 6
        with mock.patch.object(spanning, "_compiled", lambda: None):
            spans = subset_positive_span(cfg, subsets, table=table)
        norms = np.linalg.norm(stack, axis=(1, 2))
        for s, f, p, v in zip(subsets, full, spans, norms, strict=True):
            if p if controllable else f:
                rows.append((k, float(v), bool(p), [cfg.names[i] for i in s]))
    return rows


def read_listing(path, fmt):
    text = path.read_text()
    if fmt == "csv":
        got = list(csv.DictReader(io.StringIO(text)))
        return [
            (int(r["size"]), float(r["cdop"]), r["spanning"] == "true", r["thrusters"].split())
            for r in got
        ]
    if fmt == "json":
        return [(r["size"], r["cdop"], r["spanning"], r["thrusters"]) for r in json.loads(text)]
    lines = text.splitlines()
    assert lines[0].split() == ["size", "CDOP", "spans", "thrusters"]
    parts = [line.split() for line in lines[2:]]
    return [(int(p[0]), float(p[1]), p[2] == "yes", p[3:]) for p in parts]


@pytest.mark.parametrize("fmt", ["csv", "json", "table"])
@pytest.mark.parametrize("controllable", [False, True])
def test_listing_is_every_counted_subset_in_order(capsys, tmp_path, fmt, controllable):
    cfg = random_layout(np.random.default_rng(9), 11)
    layout = ta.save_config(cfg, tmp_path / "layout.toml")
    flags = ["--controllable"] if controllable else []
    out_a, out_b = tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"
    argv = ["cdop", layout, "--sizes", "6-8", "--all", "--format", fmt, *flags]
    summary = run(capsys, *argv, "--output", out_a)
    run(capsys, *argv, "--output", out_b, "--chunk-size", "37")
    assert out_a.read_bytes() == out_b.read_bytes()  # chunking does not show
    got = read_listing(out_a, fmt)
    want = brute_rows(cfg, [6, 7, 8], controllable)
    assert [(r[0], r[2], r[3]) for r in got] == [(r[0], r[2], r[3]) for r in want]
    rtol = 1e-6 if fmt == "table" else 1e-12  # the table prints 6 decimals
    np.testing.assert_allclose([r[1] for r in got], [r[1] for r in want], rtol=rtol)
    if fmt == "json":
        assert json.loads(summary)["sizes"][0]["size"] == 6  # summary on standard output


def test_an_empty_listing_is_still_a_valid_file(capsys, tmp_path):
    target = tmp_path / "none.json"
    run(capsys, "cdop", "--sizes", "7", "--controllable", "--all", "--format", "json",
        "--output", target)  # fmt: skip
    assert json.loads(target.read_text()) == []


def test_listing_is_streamed_in_bounded_memory(capsys, tmp_path):
    cfg = random_layout(np.random.default_rng(1), 18)
    layout = ta.save_config(cfg, tmp_path / "layout.toml")
    target = tmp_path / "all.csv"
    argv = ["cdop", layout, "--sizes", "7-9", "--format", "csv", "--chunk-size", "4000"]
    run(capsys, *argv, "--quiet")  # imports and kernels loaded first
    peaks = []
    for listing in ([], ["--all", "--output", target]):
        tracemalloc.start()
        try:
            run(capsys, *argv, *listing, "--quiet")
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    rows = target.read_text().count("\n") - 1
    assert rows == 31_824 + 43_758 + 48_620  # a generic layout: every subset has rank 6
    # the listing (numpy's arrays included in the traced memory) adds about one chunk's
    # rows to the peak, not the file: the rows go to the file as they come
    assert target.stat().st_size > 6e6
    assert peaks[1] - peaks[0] < 1e6, peaks


def test_plot_writes_the_histograms(capsys, tmp_path):
    figure = tmp_path / "cdop.png"
    run(capsys, "cdop", "--sizes", "7-9", "--max-groups", "0", "--plot", figure)
    assert figure.stat().st_size > 1000
    from thrustalloc.cdop_sizes import cdop_summary
    from thrustalloc.plots.cdop import plot_cdop_histograms

    found = cdop_summary(ta.load_config("paper16"), [5, 7, 8])
    fig = plot_cdop_histograms(found)
    assert len(fig.axes) == 2  # size 5 has no rank-6 subset
    for ax, s in zip(fig.axes, found[1:], strict=True):
        values, edges, _ = ax.patches[0].get_data()
        np.testing.assert_array_equal(values, s.histogram[1])
        np.testing.assert_array_equal(edges, s.histogram[0])

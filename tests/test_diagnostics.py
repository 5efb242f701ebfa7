import doctest
import importlib
import json
from itertools import combinations

import numpy as np
import pytest
from conftest import random_layout

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.diagnostics import iter_subsets, subset_cdop, subset_rank

# Table 2 of Yue & Duan 2011: (size, CDOP) as printed.
PAPER_TABLE2 = [(7, 2.7857), (7, 2.8071), (8, 2.9866), (8, 3.0067), (9, 3.1749), (9, 3.1937)]


def test_the_six_cdop_values_of_table2_are_found(paper16):
    groups = ta.cdop_groups(paper16, [7, 8, 9])
    found = {(g.size, round(g.cdop, 4)) for g in groups}
    for size, value in PAPER_TABLE2:
        assert (size, value) in found


def test_groups_partition_exactly_the_full_rank_subsets(paper16):
    for size in (6, 7, 8):
        brute_full_rank = [
            c
            for c in combinations(range(16), size)
            if np.linalg.matrix_rank(paper16.D[:, list(c)]) == 6
        ]
        groups = ta.cdop_groups(paper16, [size])
        assert sum(g.subsets for g in groups) == len(brute_full_rank)
        brute_values = sorted(ta.cdop(paper16, list(c)) for c in brute_full_rank)
        assert min(brute_values) == pytest.approx(groups[0].cdop, rel=1e-12)
        assert max(brute_values) == pytest.approx(groups[-1].cdop, rel=1e-12)


def test_vectorised_rank_matches_matrix_rank_on_random_layouts():
    rng = np.random.default_rng(7)
    cfg = random_layout(rng, 9)
    # make some subsets rank-deficient: duplicate a thruster's column
    cfg = ta.ThrusterConfig(
        names=cfg.names,
        positions=np.vstack([cfg.positions[:8], cfg.positions[:1]]),
        directions=np.vstack([cfg.directions[:8], cfg.directions[:1]]),
        f_max=1.0,
    )
    for size in (5, 6, 7):
        subsets = next(iter_subsets(cfg.n, size))
        ranks = subset_rank(cfg, subsets)
        expected = [np.linalg.matrix_rank(cfg.D[:, s]) for s in subsets]
        np.testing.assert_array_equal(ranks, expected)
        np.testing.assert_allclose(
            subset_cdop(cfg, subsets), [np.linalg.norm(cfg.D[:, s]) for s in subsets], rtol=1e-13
        )


def test_no_subset_below_six_thrusters_has_full_rank(paper16):
    assert ta.cdop_groups(paper16, range(1, 6)) == []


def test_smallest_cdop_subset_is_minimal_full_rank_and_deterministic(paper16):
    best = ta.smallest_cdop_subset(paper16, 7)
    assert np.linalg.matrix_rank(paper16.D[:, best]) == 6
    assert ta.cdop(paper16, best) == pytest.approx(ta.cdop_groups(paper16, [7])[0].cdop)
    # lexicographically first among ties
    ties = [
        c
        for c in combinations(range(16), 7)
        if np.linalg.matrix_rank(paper16.D[:, list(c)]) == 6
        and abs(ta.cdop(paper16, list(c)) - ta.cdop(paper16, best)) < 1e-12
    ]
    assert tuple(best.tolist()) == ties[0]
    np.testing.assert_array_equal(ta.smallest_cdop_subset(paper16, 7), best)


def test_cli_cdop_json_and_csv(capsys):
    assert main(["cdop", "--sizes", "7-8", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"layout", "thrusters", "counted", "fine_bins", "sizes"}
    assert [s["size"] for s in doc["sizes"]] == [7, 8]
    paper16 = ta.load_config("paper16")
    for s in doc["sizes"]:
        groups = ta.cdop_groups(paper16, [s["size"]])
        assert s["groups"] == [{"cdop": g.cdop, "subsets": g.subsets} for g in groups]
        assert s["rank6"] == s["count"] == sum(g.subsets for g in groups)
    assert main(["cdop", "paper16", "--sizes", "7", "--format", "csv"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("size,subsets,rank6,spanning,counted,count,cdop_min,cdop_p5")
    assert lines[1].startswith("7,11440,4096,0,rank6,4096,2.742")
    argv = ["cdop", "paper16", "--sizes", "7", "--format", "csv", "--csv-table", "groups"]
    assert main(argv) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "size,cdop,subsets"
    assert sum(int(line.split(",")[2]) for line in lines[1:]) == sum(
        g.subsets for g in ta.cdop_groups(paper16, [7])
    )


@pytest.mark.parametrize("sizes", ["0-3", "7-17", "x", ""])
def test_cli_bad_sizes_exit_2(capsys, sizes):
    assert main(["cdop", "--sizes", sizes]) == 2
    assert "--sizes" in capsys.readouterr().err


def test_cli_unknown_format_exit_2(capsys):
    with pytest.raises(SystemExit, match=r"^2$") as info:  # argparse's usage error
        main(["cdop", "--format", "xml"])
    assert info.value.code == 2


# Modules of the CDOP and analysis stack whose docstrings carry examples.
DOCTESTED = (
    "thrustalloc.subsets",
    "thrustalloc.diagnostics",
    "thrustalloc.spanning",
    "thrustalloc.full_rank",
    "thrustalloc.grouping",
    "thrustalloc.subset_search",
    "thrustalloc.analysis.ball",
    "thrustalloc.analysis.com",
    "thrustalloc.execution_errors.sampling",
    "thrustalloc.execution_errors.inputs",
    "thrustalloc.execution_errors.progress",
)


@pytest.mark.parametrize("name", DOCTESTED)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0


def test_controllable_cdop_groups_is_exported_beside_its_smallest_subset(paper16):
    from thrustalloc.sweeps import iter_cdop_groups

    assert "controllable_cdop_groups" in ta.__all__
    groups = ta.controllable_cdop_groups(paper16, range(1, 17))
    assert groups == list(iter_cdop_groups(paper16, range(1, 17), controllable=True))
    # the smallest group of each size holds the smallest-CDOP positively spanning subset
    for size in sorted({g.size for g in groups}):
        best = ta.smallest_cdop_controllable_subset(paper16, size)
        first = min(g.cdop for g in groups if g.size == size)
        assert ta.cdop(paper16, best) == pytest.approx(first, rel=1e-9)

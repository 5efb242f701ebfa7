"""One check of allocator names and options: the same mistake, the same OptionError."""

from __future__ import annotations

import re

import pytest

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class
from thrustalloc.cli import main
from thrustalloc.sim import campaign, default_scenario, load_scenario, simulate

SHORT = default_scenario(duration=1.0)
LP_OPTIONS = ", ".join(get_allocator_class("lp").option_names())
TYPO = f"lp: unknown option 'bakend'; its options are: {LP_OPTIONS}"
AVAILABLE = ", ".join(ta.available_allocators())


def test_option_error_is_also_what_python_raises_for_an_unknown_keyword():
    assert issubclass(ta.OptionError, ta.ThrustAllocError)
    assert issubclass(ta.OptionError, ValueError) and issubclass(ta.OptionError, TypeError)
    cfg = ta.load_config("paper16")
    with pytest.raises(TypeError, match="unknown option 'bakend'"):  # sklearn-style callers
        ta.allocator("lp", cfg, bakend="highs")


def test_an_option_typo_is_one_option_error_from_every_library_entry(paper16, table1):
    calls = {
        "allocator": lambda: ta.allocator("lp", paper16, bakend="highs"),
        "compare": lambda: ta.compare(paper16, table1, "lp", options={"lp": {"bakend": 1}}),
        "simulate": lambda: simulate(SHORT, "lp", options={"lp": {"bakend": 1}}),
        "campaign": lambda: campaign(SHORT, "lp", runs=1, options={"lp": {"bakend": 1}}),
        "scenario": lambda: simulate(SHORT.replace(options={"lp": {"bakend": 1}}), "lp"),
    }
    for call in calls.values():
        with pytest.raises(ta.OptionError, match=f"^{re.escape(TYPO)}$"):
            call()


def _scenario_file(tmp_path, text):
    path = tmp_path / "typo.toml"
    path.write_text("duration = 1.0\n" + text, encoding="utf-8")
    return path


def test_an_option_typo_in_a_scenario_file_names_the_file_and_the_table(tmp_path, capsys):
    path = _scenario_file(tmp_path, "[options.lp]\nbakend = 'highs'\n")
    expected = f"{path}: options.lp: unknown option 'bakend'; its options are: {LP_OPTIONS}"
    with pytest.raises(ta.OptionError, match=f"^{re.escape(expected)}$"):
        load_scenario(path)
    with pytest.raises(ta.OptionError, match=re.escape(expected)):
        simulate(path)
    assert main(["simulate", str(path)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == f"thrustalloc simulate: error: {expected}\n"


def test_an_unknown_allocator_is_one_option_error_everywhere(tmp_path, capsys, paper16, table1):
    expected = f"unknown allocator 'lpx'; available: {AVAILABLE}"
    for call in (
        lambda: ta.allocator("lpx", paper16),
        lambda: ta.compare(paper16, table1, ["lp", "lpx"]),
        lambda: simulate(SHORT, ["lp", "lpx"]),
        lambda: campaign(SHORT, "lpx", runs=1),
    ):
        with pytest.raises(ta.OptionError, match=f"^{re.escape(expected)}$"):
            call()
    path = _scenario_file(tmp_path, "allocators = ['lp', 'lpx']\n")
    with pytest.raises(ta.OptionError, match=f"^{re.escape(f'{path}: allocators: {expected}')}$"):
        load_scenario(path)
    for argv in (["simulate", str(path)], ["simulate", "--allocators", "lp,lpx"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expected in err, err
    assert main(["compare", "--allocators", "lpx"]) == 2
    assert capsys.readouterr().err == f"thrustalloc compare: error: --allocators: {expected}\n"


def test_a_repeated_allocator_is_refused_in_a_scenario_file_too(tmp_path):
    path = _scenario_file(tmp_path, "allocators = ['lp', 'lp']\n")
    with pytest.raises(ta.OptionError, match="allocators: allocator 'lp' given twice"):
        load_scenario(path)
    with pytest.raises(ta.OptionError, match="allocator 'lp' given twice"):
        simulate(SHORT, ["lp", "lp"])


def test_scenario_options_for_allocators_not_run_are_kept_but_given_ones_are_checked():
    sc = SHORT.replace(options={"qp": {"eps": 1e-6}})
    assert simulate(sc, "lp", options={"lp": {"backend": "highs"}}).allocators == ("lp",)
    with pytest.raises(ta.OptionError, match="options given for 'qp', which is not run; run: lp"):
        simulate(sc, "lp", options={"qp": {"eps": 1e-6}})

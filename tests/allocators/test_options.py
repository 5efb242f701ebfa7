"""One check of allocator names and options: the same mistake, the same OptionError.

Also: one name, ``weights``, for per-thruster weights; ``thrust_weights`` deprecated.
"""

from __future__ import annotations

import pickle
import re

import numpy as np
import pytest
from conftest import qp_reference

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.allocators.failed import failed_allocator
from thrustalloc.cli import main
from thrustalloc.sim import campaign, default_scenario, load_scenario, simulate
from thrustalloc.solvers import QP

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


# ---------------------------------------------------------------------- weights
WEIGHTS = np.linspace(0.5, 2.0, 16)


def test_every_allocator_with_per_thruster_weights_calls_them_weights():
    for name in ta.available_allocators():
        names = get_allocator_class(name).option_names()
        assert "thrust_weights" not in names, name
        if name in ("lp", "qp"):
            assert "weights" in names, name
    assert get_allocator_class("qp").renamed_options == {"thrust_weights": "weights"}


def test_qp_weights_are_the_regularisation_weights(paper16, table1):
    """Against quadprog called directly on the objective qp states, with W_u = weights."""
    cfg = paper16
    qp = ta.allocator("qp", cfg, weights=WEIGHTS)
    plain = ta.allocator("qp", cfg)
    wv = wrench_weights(cfg)
    f_ref = cfg.f_max.max()
    M = (wv / f_ref)[:, None] * cfg.D * cfg.f_max
    P = 2.0 * (M.T @ M + 1e-6 * np.diag(WEIGHTS**2))
    moved = 0
    for C in table1.wrenches:
        q = -2.0 * M.T @ (wv * C / f_ref)
        problem = QP(0.5 * (P + P.T), q, lb=cfg.f_min / cfg.f_max, ub=np.ones(cfg.n))
        ref = qp_reference(problem) * cfg.f_max
        got = qp.allocate(C).thrusts
        np.testing.assert_allclose(got / cfg.f_max, ref / cfg.f_max, atol=1e-6)
        moved += np.abs(got - plain.allocate(C).thrusts).max() > 1e-4 * cfg.f_max.max()
    assert moved  # the weights change the answer


def test_thrust_weights_is_taken_with_a_deprecation_warning(paper16, table1):
    with pytest.warns(DeprecationWarning, match="thrust_weights is deprecated.*use weights") as w:
        old = ta.allocator("qp", paper16, thrust_weights=WEIGHTS)
    assert w[0].filename == __file__  # the caller's line, not thrustalloc's
    new = ta.allocator("qp", paper16, weights=WEIGHTS)
    assert dict(old.options) == dict(new.options)
    assert old.options["weights"] == tuple(WEIGHTS) and "thrust_weights" not in old.options
    for C in table1.wrenches:
        np.testing.assert_array_equal(old.allocate(C).thrusts, new.allocate(C).thrusts)
    with pytest.warns(DeprecationWarning, match="use weights"):
        assert old.thrust_weights == new.weights
    clone = pickle.loads(pickle.dumps(old))  # rebuilt with weights=: no warning
    fresh = ta.allocator("qp", paper16, weights=WEIGHTS)
    np.testing.assert_array_equal(clone.allocate(C).thrusts, fresh.allocate(C).thrusts)


def test_weights_and_thrust_weights_together_are_an_option_error(paper16):
    with pytest.raises(ta.OptionError, match="not both weights and thrust_weights"):
        ta.allocator("qp", paper16, weights=WEIGHTS, thrust_weights=WEIGHTS)


def test_bad_qp_weights_name_the_option(paper16):
    with pytest.raises(ta.OptionError, match="weights: expected 16 positive finite numbers"):
        ta.allocator("qp", paper16, weights=np.zeros(16))


def test_failed_allocator_cuts_qp_weights_to_the_working_thrusters(paper16):
    alloc = failed_allocator("qp", paper16, ["T1"], weights=WEIGHTS)
    assert alloc.options["weights"] == tuple(WEIGHTS)
    assert alloc.inner.options["weights"] == tuple(WEIGHTS[1:])


def test_compare_takes_the_former_name_and_notes_the_deprecation(paper16, table1):
    old = ta.compare(
        paper16, table1, allocators=["qp"], options={"qp": {"thrust_weights": WEIGHTS}}
    )
    new = ta.compare(paper16, table1, allocators=["qp"], options={"qp": {"weights": WEIGHTS}})
    assert [r.fuel for r in old.records] == [r.fuel for r in new.records]
    (notes,) = [s.notes for s in old.summaries]
    assert any("thrust_weights is deprecated" in note for note in notes)
    assert new.summaries[0].notes == ()

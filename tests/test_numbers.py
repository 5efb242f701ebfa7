"""Numbers from files, the command line and the API: one conversion, one line of error.

Every entry point is fed a corpus of hostile numbers (1e308, -1e308, 1e400 as text, NaN,
inf, complex, booleans, integers beyond the float range, text); each value either works
or is refused with one line of the project's own error (exit 2 from the command line),
never a traceback, an ``OverflowError``, a ``TypeError`` or a numpy warning (the suite
runs with warnings as errors). A layout is refused where its scale would break a build,
and every allocator builds and answers at the bound.
"""

import json
import math

import numpy as np
import pytest
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.config import MAX_ARM, MAX_SCALE
from thrustalloc.errors import ConfigError, DemandError, OptionError, ThrustAllocError
from thrustalloc.numeric import norm, number, real_array
from thrustalloc.pulses import PulseModulator

#: Values as Python objects: each is either a usable float or refused.
HOSTILE = [
    0.02,
    np.float32(0.02),
    np.int64(0),
    1e308,
    -1e308,
    math.nan,
    math.inf,
    -math.inf,
    1 + 2j,
    np.complex128(0.5),
    True,
    np.bool_(False),
    10**400,
    -(10**400),
    "0.01",
    "1e400",
    "abc",
    None,
    [0.01],
    np.longdouble("1e4000"),
]
#: Values as command-line text.
HOSTILE_TEXT = ["1e308", "-1e308", "1e400", "nan", "inf", "-inf", "1+2j", "True", "1" * 400, "x"]


def refused_or_float(call, value, error=ThrustAllocError):
    """``call(value)``; a refusal must be one line of ``error``."""
    try:
        return call(value)
    except error as exc:
        assert "\n" not in str(exc) and str(exc), repr(exc)
        return exc


def is_real_number(v):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


# ---------------------------------------------------------------------- the one conversion
@pytest.mark.parametrize("value", HOSTILE, ids=repr)
def test_number_takes_real_finite_numbers_only(value):
    got = refused_or_float(lambda v: number(v, "x", OptionError), value, OptionError)
    if is_real_number(value):
        assert got == float(value)
    else:
        assert isinstance(got, OptionError)


def test_real_array_refuses_each_class_and_names_the_element():
    cases = {
        "[1]: must be a finite number, found an integer of 401 digits": [0.0, 10**400],
        "[2]: must be a finite number, found nan": [0.0, 1.0, math.nan],
        "[0]: expected a number, found true/false": [True, 1.0],
        "complex": np.array([1.0 + 0j, 2.0]),
        "expected a real number, found complex": [1.0, 2j],
        "masked": np.ma.masked_array([1.0, 2.0], mask=[False, True]),
        "text": "0.1",
    }
    for fragment, value in cases.items():
        with pytest.raises(ConfigError, match=r"^f_max.*" + fragment.replace("[", r"\[")):
            real_array(value, "f_max")
    # numbers are taken as they are, in any container
    assert real_array([np.float32(0.5), np.int8(2), 3], "f").tolist() == [0.5, 2.0, 3.0]
    assert real_array(np.array([1e308, -1e308]), "f").tolist() == [1e308, -1e308]
    assert real_array([math.inf], "r", allow_inf=True).tolist() == [math.inf]


def test_norm_does_not_overflow_where_the_norm_is_a_float():
    assert norm(np.array([3e307, 4e307])) == pytest.approx(5e307, rel=1e-15)
    assert norm(np.array([1e308, 0.0, 1e308])) == pytest.approx(math.sqrt(2) * 1e308, rel=1e-15)
    x = np.array([0.3, -0.1, 2.0])
    assert norm(x) == float(np.linalg.norm(x))  # bit for bit where nothing overflows


# ---------------------------------------------------------------------- layouts
def scaled(config, f_scale=1.0, pos_scale=1.0):
    return ta.ThrusterConfig(
        config.names,
        config.positions * pos_scale,
        config.directions,
        config.f_max * f_scale,
    )


@pytest.mark.parametrize("f_max", [1e160, 1e200, 1e300])
def test_a_layout_beyond_the_scale_bound_is_refused_at_once(paper16, f_max):
    with pytest.raises(ConfigError, match=r"thruster 'T1' \(#1\): f_max = .* at most 1e\+100"):
        scaled(paper16, f_max / float(paper16.f_max[0]))


def test_positions_beyond_the_arm_bound_are_refused(paper16):
    with pytest.raises(ConfigError, match=r"at most 1e\+06 m"):
        scaled(paper16, pos_scale=1e7)
    with pytest.raises(ConfigError, match=r"com: .*at most 1e\+06 m"):
        paper16.with_com([2e6, 0.0, 0.0])


def test_complex_and_overflowing_layout_numbers_are_config_errors(paper16):
    n = paper16.n
    bad_f_max = [
        np.full(n, 0.04 + 0j),
        [0.04] * (n - 1) + [10**400],
        [0.04] * (n - 1) + [True],
    ]
    for f_max in bad_f_max:
        with pytest.raises(ConfigError):
            ta.ThrusterConfig(paper16.names, paper16.positions, paper16.directions, f_max)


@pytest.mark.parametrize("name", ["pinv", "lp", "qp", "nullspace", "onoff"])
def test_every_allocator_builds_and_answers_at_the_scale_bound(paper16, name):
    arm = float(np.abs(paper16.positions).max())
    big = scaled(paper16, MAX_SCALE / max(1.0, arm) / float(paper16.f_max.max()))
    far = scaled(paper16, pos_scale=MAX_ARM / arm)
    for cfg in (big, far):
        f = 0.3 * cfg.f_max
        wrench = cfg.D @ f
        result = ta.allocator(name, cfg).allocate(wrench)
        assert result.status.value == "optimal", (name, result.message)
        scale = float(np.abs(cfg.D).max() * cfg.f_max.max())
        assert norm(result.residual) <= 1e-9 * scale
        if name == "lp":  # least fuel, against HiGHS on the same problem, rescaled to 1
            s = float(cfg.f_max.max())
            ref = linprog(
                np.ones(cfg.n),
                A_eq=cfg.D / np.abs(cfg.D).max(axis=1, keepdims=True),
                b_eq=wrench / s / np.abs(cfg.D).max(axis=1),
                bounds=list(zip(cfg.f_min / s, cfg.f_max / s, strict=True)),
                method="highs",
            )
            assert ref.status == 0
            assert result.fuel / s == pytest.approx(ref.fun, rel=1e-7)


def write_layout(tmp_path, f_max):
    text = (
        "[[thrusters]]\nname = 'A'\nposition = [0.0, 0.5, 0.0]\ndirection = [1.0, 0.0, 0.0]\n"
        f"f_max = {f_max}\n"
    )
    path = tmp_path / "layout.toml"
    path.write_text(text)
    return path


def cli_one_line(argv, capsys, *fragments):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Warning" not in err
    for frag in fragments:
        assert frag in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize(
    "f_max", ["1e200", "1e400", "nan", "inf", "true", "'0.04'", "1" + "0" * 400, "1e-400"]
)
def test_compare_on_a_layout_with_a_bad_f_max_is_one_line(tmp_path, capsys, f_max):
    path = write_layout(tmp_path, f_max)
    line = cli_one_line(["compare", str(path), "--allocators", "lp,qp"], capsys, str(path))
    assert "f_max" in line


# ---------------------------------------------------------------------- set_limits, options
@pytest.mark.parametrize("value", HOSTILE, ids=repr)
@pytest.mark.parametrize("name", ["lp", "qp", "nullspace"])
def test_set_limits_takes_each_number_or_refuses_it_in_one_line(paper16, name, value):
    a = ta.allocator(name, paper16)
    before = a.limits
    got = refused_or_float(lambda v: a.set_limits(f_max={"T1": v}), value, OptionError)
    if isinstance(got, OptionError):
        assert "T1" in str(got)
        assert np.array_equal(a.limits[1], before[1])  # nothing changed
    else:
        assert a.limits[1][0] == float(value)  # only values within the rated range pass
    # whole arrays too: complex is refused, not cast with a ComplexWarning
    arr = np.full(paper16.n, 0.02, dtype=complex)
    with pytest.raises(OptionError, match="complex"):
        a.set_limits(f_max=arr)


@pytest.mark.parametrize("value", HOSTILE, ids=repr)
def test_rate_options_take_each_number_or_refuse_it(paper16, value):
    for opts in ({"max_rate": value, "dt": 0.1}, {"max_rate": 0.02, "dt": value}):
        got = refused_or_float(lambda o: ta.allocator("lp", paper16, **o), opts, OptionError)
        if not isinstance(got, OptionError):
            assert got.max_rate is not None and got.dt is not None


@pytest.mark.parametrize("value", HOSTILE, ids=repr)
def test_allocator_options_take_each_number_or_refuse_it(paper16, value):
    n = paper16.n
    options = [
        ("qp", {"eps": value}),
        ("qp", {"residual_tol": value}),
        ("qp", {"preferred": [value] * n}),
        ("lp", {"weights": [value] * n}),
        ("onoff", {"min_on_time": value, "period": 0.1}),
        ("onoff", {"period": value}),
    ]
    for name, opts in options:
        refused_or_float(lambda o, name=name: ta.allocator(name, paper16, **o), opts, OptionError)


@pytest.mark.parametrize("value", HOSTILE, ids=repr)
def test_demands_failures_and_studies_take_each_number_or_refuse_it(paper16, value):
    refused_or_float(lambda v: ta.Demands.from_array([[0.0] * 5 + [v]]), value, DemandError)
    refused_or_float(
        lambda v: ta.apply_failures(paper16, stuck={"T1": v}), value, ThrustAllocError
    )


# ---------------------------------------------------------------------- PulseModulator
def test_pulse_modulator_at_the_float_range_gives_whole_periods_without_warnings():
    pm = PulseModulator([0.04, 0.04, 0.0], 0.1, min_on_time=0.02, mode="remainder")
    t = pm.on_times([1e308, -1e308, 1e308])
    assert t.tolist() == [0.1, 0.0, 0.0]  # full, none, and a thruster that cannot fire
    off = PulseModulator([0.04, 0.04], 0.1, off_pulsing=True)
    assert off.on_times([1e308, -1e308]).tolist() == [0.1, 0.0]
    # and below f_max the on-time is F / f_max * period, as before
    assert pm.on_times([0.02, 0.0, 0.0])[0] == 0.02 / 0.04 * 0.1


@pytest.mark.parametrize(
    "thrusts", [[1 + 0j, 0.0], np.array([0.01, 0.02], dtype=complex), [True, 0.0], [10**400, 0.0]]
)
def test_pulse_modulator_refuses_non_real_thrusts_with_an_option_error(thrusts):
    pm = PulseModulator([0.04, 0.04], 0.1)
    with pytest.raises(OptionError, match="thrusts"):
        pm.on_times(thrusts)


@pytest.mark.parametrize("value", HOSTILE, ids=repr)
def test_pulse_modulator_options_take_each_number_or_refuse_it(value):
    for args, kw in (
        (([value, 0.04], 0.1), {}),
        (([0.04, 0.04], value), {}),
        (([0.04, 0.04], 0.1), {"min_on_time": value}),
        (([0.04, 0.04], 0.1), {"level_on": value}),
    ):
        refused_or_float(lambda a, kw=kw: PulseModulator(*a, **kw), args, OptionError)


# ---------------------------------------------------------------------- the command line
def test_compare_on_a_demand_at_the_float_range_prints_no_warning(tmp_path, capsys):
    path = tmp_path / "d.csv"
    path.write_text("name,Tx,Ty,Tz,Fx,Fy,Fz\nbig,0,0,1e308,0,0,0\nboth,-1e308,0,0,0,0,-1e308\n")
    assert main(["compare", "--demands", str(path), "--format", "json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    rows = json.loads(out)
    rows = rows["results"] if isinstance(rows, dict) else rows
    lp = [r for r in rows if r["allocator"] == "lp"]
    assert {r["status"] for r in lp} == {"saturated"}


@pytest.mark.parametrize("text", HOSTILE_TEXT)
def test_demand_file_numbers_work_or_are_one_line(tmp_path, capsys, text):
    path = tmp_path / "d.csv"
    path.write_text(f"name,Tx,Ty,Tz,Fx,Fy,Fz\nd1,0,0,{text},0,0,0\n")
    code = main(["compare", "--demands", str(path), "--allocators", "lp"])
    _, err = capsys.readouterr()
    if code == 0:
        assert err == "" and float(text) in (1e308, -1e308)
    else:
        assert code == 2 and len(err.strip().splitlines()) == 1 and str(path) in err


@pytest.mark.parametrize("text", HOSTILE_TEXT)
@pytest.mark.parametrize(
    "argv",
    [
        ["check", "paper16", "--length={}"],
        ["check", "paper16", "--com-sweep", "x", "--com-offsets={}"],
        ["montecarlo", "--sigma={}", "--samples", "10", "--allocators", "lp"],
        ["compare", "--stuck", "T3={}", "--allocators", "lp"],
        ["export-c", "paper16", "--max-rate={}", "--dt", "0.1", "--out", "{tmp}"],
        ["export-c", "paper16", "--dt={}", "--max-rate", "0.1", "--out", "{tmp}"],
        ["simulate", "--pulses", "plain", "--min-on-time={}", "--allocators", "pinv"],
    ],
    ids=lambda a: " ".join(a[:3]) if isinstance(a, list) else a,
)
def test_command_line_numbers_work_or_are_one_line(tmp_path, capsys, argv, text):
    args = [a.replace("{}", text).replace("{tmp}", str(tmp_path)) for a in argv]
    if text not in ("1e308", "-1e308"):  # the cheap refusals only: no study is run
        cli_one_line(args, capsys, text[:20] if text != "1" * 400 else "")


@pytest.mark.parametrize(
    "line",
    [
        "duration = 1e400",
        "duration = nan",
        "control_period = true",
        "duration = '1.0'",
        "duration = 1" + "0" * 400,
        "[controller]\nattitude_bandwidth = 1" + "0" * 400,
    ],
)
def test_scenario_numbers_are_one_line(tmp_path, capsys, line):
    path = tmp_path / "sc.toml"
    path.write_text(line + "\n")
    cli_one_line(["simulate", str(path)], capsys, str(path))


@pytest.mark.parametrize("value", HOSTILE, ids=repr)
def test_harness_and_analysis_numbers_work_or_are_one_line(paper16, value):
    from thrustalloc.sim import Dispersions, RigidBody, Scenario

    calls = [
        lambda v: Scenario(layout=paper16, target_position=[v, 0.0, 0.0]),
        lambda v: Scenario(layout=paper16, thrust_scale=[v] * paper16.n),
        lambda v: Scenario(layout=paper16, duration=v),
        lambda v: RigidBody(mass=v),
        lambda v: RigidBody(inertia=[v, 3.0, 3.0]),
        lambda v: Dispersions(attitude_deg=v),
        lambda v: ta.com_sweep(paper16, "x", [v]),
        lambda v: ta.inscribed_ball(paper16, length=v),
        lambda v: paper16.with_com([v, 0.0, 0.0]),
    ]
    for call in calls:
        refused_or_float(call, value, ThrustAllocError)

"""``thrustalloc simulate`` and scenario files: output formats and bad input."""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.sim import load_scenario, simulate

SHORT = """
name = "short"
duration = 20.0
allocators = ["lp", "qp"]

[plant]
mass = 40.0
inertia = [1.0, 2.0, 2.5]

[initial]
rate = [0.0, 0.0, 0.01]

[target]
attitude = {axis = [0, 0, 1], angle_deg = 10}
position = [0.5, 0, 0]

[controller]
attitude_bandwidth = 0.1

[settling]
attitude_deg = 1.0
"""


def _write(tmp_path: Path, text: str, name: str = "sc.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def test_scenario_file_is_read(tmp_path):
    sc = load_scenario(_write(tmp_path, SHORT))
    assert sc.name == "short" and sc.duration == 20.0 and sc.allocators == ("lp", "qp")
    assert sc.body.mass == 40.0 and np.allclose(np.diag(sc.body.inertia), [1, 2, 2.5])
    assert np.allclose(sc.target_attitude, [np.cos(np.radians(5)), 0, 0, np.sin(np.radians(5))])
    assert sc.gains.attitude_bandwidth == 0.1 and sc.gains.position_bandwidth == 0.015
    assert sc.settling.attitude_deg == 1.0 and sc.settling.position_m == 0.05
    assert np.allclose(sc.initial.rate, [0, 0, 0.01])


def test_cli_json_records(tmp_path, capsys):
    path = _write(tmp_path, SHORT)
    assert main(["simulate", str(path), "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["allocator"] for r in rows] == ["lp", "qp"]
    need = {
        "allocator",
        "fuel_Ns",
        "settling_time_s",
        "final_attitude_error_deg",
        "final_position_error_m",
        "statuses",
        "allocate_time_us_median",
    }
    for r in rows:
        assert need <= set(r)
        assert r["settling_time_s"] is None  # 20 s is too short to settle
        assert sum(r["statuses"].values()) == 200
        assert r["fuel_Ns"] > 0
    # the same numbers as the library
    lib = simulate(load_scenario(path))
    assert rows[0]["fuel_Ns"] == pytest.approx(lib[0].fuel_Ns, rel=1e-12)
    assert rows[1]["final_attitude_error_deg"] == pytest.approx(
        lib[1].final_attitude_error_deg, rel=1e-9
    )


def test_cli_table_csv_output_and_plot(tmp_path, capsys):
    path = _write(tmp_path, SHORT)
    assert main(["simulate", str(path), "--allocators", "lp"]) == 0
    out = capsys.readouterr().out
    assert "short: 16 thrusters, 40 kg, 20 s" in out
    assert "never" in out and "200/0/0/0" in out
    assert all(len(line) <= 99 for line in out.splitlines())
    csv_file, png = tmp_path / "out.csv", tmp_path / "fig.png"
    argv = ["simulate", str(path), "--format", "csv", "--output", str(csv_file)]
    assert main([*argv, "--plot", str(png)]) == 0
    lines = csv_file.read_text().splitlines()
    assert lines[0].startswith("allocator,scenario,fuel_Ns,settling_time_s")
    assert len(lines) == 3 and "optimal=200" in lines[1]
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_cli_pulses_option(tmp_path, capsys):
    path = _write(tmp_path, SHORT)
    argv = ["simulate", str(path), "--allocators", "lp", "--format", "json"]
    assert main([*argv, "--pulses", "remainder", "--min-on-time", "0.02"]) == 0
    pulsed = json.loads(capsys.readouterr().out)[0]
    assert main(argv) == 0
    smooth = json.loads(capsys.readouterr().out)[0]
    assert pulsed["final_attitude_error_deg"] != smooth["final_attitude_error_deg"]


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("durations = 10.0\n", "unknown key 'durations'; did you mean 'duration'"),
        ("duration = 'long'\n", "duration: expected a number, found text"),
        ("duration = 10.05\n", "whole number of control periods"),
        ("dynamics_step = 0.5\n", "must not exceed the control period"),
        ("allocators = ['lp', 'nope']\n", "unknown allocator 'nope'; available:"),
        ("allocators = 'lp'\n", "allocators: expected a list"),
        ("layout = 'missing.toml'\n", "missing.toml: no such file"),
        ("[plant]\nmas = 3\n", "plant: unknown key 'mas'; did you mean 'mass'"),
        ("[plant]\nmass = -3\n", "plant: mass: must be > 0"),
        ("[plant]\ninertia = [1, 2]\n", "plant: inertia: expected 3 numbers"),
        ("[plant]\ninertia = [1, -2, 3]\n", "positive definite"),
        ("[target]\nattitude = [1, 1, 0, 0]\n", "unit norm"),
        ("[target]\nattitude = {axis = [0, 0, 1]}\n", "missing field 'angle_deg'"),
        ("[target]\nposition = [1, 2]\n", "target: position: expected 3 numbers"),
        ("[controller]\nattitude_gain = 1\n", "did you mean 'attitude_damping'"),
        ("[settling]\nattitude_deg = 0\n", "settling: attitude_deg: must be > 0"),
        ("[[events]]\nkind = 'off'\ntime = 1.0\n", "events #1: missing field 'thruster'"),
        (
            "[[events]]\nkind = 'broken'\nthruster = 'T1'\ntime = 1.0\n",
            "kind 'broken': unknown; use one of off, stuck",
        ),
        ("[[events]]\nkind = 'stuck'\nthruster = 'T1'\ntime = 1.0\n", "missing field 'thrust'"),
        (
            "[[events]]\nkind = 'off'\nthruster = 'T99'\ntime = 1.0\n",
            "thruster 'T99': unknown; valid names are T1",
        ),
        (
            "[[events]]\nkind = 'stuck'\nthruster = 'T1'\ntime = 1.0\nthrust = 0.5\n",
            "outside its limits [0, 0.04] N",
        ),
        (
            "[[events]]\nkind = 'off'\nthruster = 'T1'\ntime = 1.0\ndelay = -1\n",
            "must be >= 0",
        ),
        ("[pulses]\nmode = 'pwm'\n", "pulses:"),
        ("[pulses]\nmin_on_time = 0.5\n", "pulses:"),
        ("[pulses]\nmin_ontime = 0.02\n", "did you mean 'min_on_time'"),
        ("[options]\nlp = 3\n", "options: expected tables"),
        ("[options.lp]\nbakend = 'highs'\n", "options.lp: unknown option 'bakend'"),
        ("[options.lpp]\nbackend = 'highs'\n", "options.lpp: unknown allocator 'lpp'"),
        ("duration = [\n", "does not parse as TOML"),
    ],
)
def test_bad_scenario_files_get_one_line_and_exit_2(tmp_path, capsys, text, expect):
    path = _write(tmp_path, text)
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    assert expect in err
    assert str(path) in err
    with pytest.raises(ta.ThrustAllocError, match=re.escape(expect)):
        simulate(path, allocators=None)


def test_bad_cli_arguments_exit_2_before_any_work(tmp_path, capsys):
    cases = [
        (["--plot", str(tmp_path / "fig.gif")], "unknown extension '.gif'"),
        (["--output", str(tmp_path / "no" / "out.txt")], "does not exist"),
        (["--output", str(tmp_path)], "is a directory"),
        (["--plot", str(tmp_path / "no" / "fig.png")], "--plot"),
        (["--allocators", "lp,,qp"], "empty name"),
        (["--allocators", "nope"], "unknown allocator 'nope'"),
        (["--min-on-time", "0.02"], "needs --pulses"),
        (["--pulses", "plain", "--min-on-time", "0.5"], "--pulses/--min-on-time"),
        (["--backend", "nosuch"], "nosuch"),
        ([str(tmp_path / "none.toml")], "no such file"),
        ([str(_write(tmp_path, "", "sc.yaml"))], "use .toml"),
    ]
    for extra, expect in cases:
        assert main(["simulate", *extra]) == 2, extra
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expect in err, (extra, err)
    assert not (tmp_path / "fig.gif").exists()


def test_relative_layout_is_found_next_to_the_scenario(tmp_path):
    cfg = ta.load_config("paper16")
    ta.save_config(cfg.subset([f"T{i}" for i in range(1, 17)]), tmp_path / "layout.toml")
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    sc = load_scenario(_write(tmp_path, "layout = 'layout.toml'\nduration = 1.0\n"))
    assert sc.layout.n == 16
    assert sc.name == "sc"

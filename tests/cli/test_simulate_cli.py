"""``thrustalloc simulate`` and scenario files: output formats and bad input."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.sim import load_scenario, simulate
from thrustalloc.sim.controller import PDController as PDCONTROLLER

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


# ---------------------------------------------------------------------- inputs kept
def _refuse_work(monkeypatch):
    def boom(*_a, **_k):
        raise AssertionError("work started before the outputs were checked")

    monkeypatch.setattr("thrustalloc.sim.simulate", boom)
    monkeypatch.setattr("thrustalloc.sim.campaign", boom)


def _one_line_exit_2(capsys, argv, *fragments):
    assert main([str(a) for a in argv]) == 2, argv
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for frag in fragments:
        assert frag in err, (frag, err)


def test_output_onto_any_input_of_the_scenario_is_refused_before_any_work(
    tmp_path, capsys, monkeypatch
):
    ta.save_config(ta.load_config("paper16"), tmp_path / "layout.toml")
    path = _write(tmp_path, "layout = 'layout.toml'\nduration = 1.0\n")
    (tmp_path / "hard.toml").hardlink_to(path)
    (tmp_path / "soft.toml").symlink_to(path)
    (tmp_path / "lay-link.toml").symlink_to(tmp_path / "layout.toml")
    sub = tmp_path / "sub"
    sub.mkdir()
    before = {p: p.read_bytes() for p in (path, tmp_path / "layout.toml")}
    _refuse_work(monkeypatch)
    monkeypatch.chdir(sub)
    targets = [
        path,
        "../sc.toml",
        tmp_path / "." / "sc.toml",
        tmp_path / "hard.toml",
        tmp_path / "soft.toml",
        tmp_path / "layout.toml",
        "../layout.toml",
        tmp_path / "lay-link.toml",
    ]
    for target in targets:
        for extra in ([], ["--runs", "2"], ["--format", "json"]):
            _one_line_exit_2(
                capsys, ["simulate", path, "--output", target, *extra], "input file", "overwrite"
            )
    assert {p: p.read_bytes() for p in before} == before


def _read_only_folder(tmp_path):
    """A folder nothing can be written into, even by root (None when there is none)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return folder
    if shutil.which("chattr") is None:
        return None
    done = subprocess.run(["chattr", "+i", str(folder)], capture_output=True)
    return folder if done.returncode == 0 else None


def _writable_again(folder):
    if folder is not None:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
        folder.chmod(0o755)


@pytest.mark.parametrize("flag, name", [("--output", "out.json"), ("--plot", "fig.png")])
def test_output_into_a_folder_that_cannot_be_written_is_refused_before_any_work(
    tmp_path, capsys, monkeypatch, flag, name
):
    _refuse_work(monkeypatch)
    # /proc takes no new files, whoever asks
    _one_line_exit_2(capsys, ["simulate", flag, f"/proc/{name}"], flag, "cannot write")
    folder = _read_only_folder(tmp_path)
    if folder is None:
        pytest.skip("no way to make a read-only folder here (root without chattr)")
    try:
        _one_line_exit_2(capsys, ["simulate", flag, folder / name], flag, "cannot write")
        assert not list(folder.iterdir())
    finally:
        _writable_again(folder)


# ---------------------------------------------------------------------- Ctrl-C
class _CtrlC:
    """A controller that presses Ctrl-C at its ``at``-th call (in-process runs)."""

    def __init__(self, at):
        self.at, self.calls = at, 0

    def __call__(self, _state, _t):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return np.zeros(6)


def test_interrupted_campaign_keeps_every_finished_run():
    from thrustalloc.interrupts import Interrupted
    from thrustalloc.sim import campaign, default_scenario

    sc = default_scenario(duration=1.0)  # 10 controller calls per run
    with pytest.raises(Interrupted, match="interrupted") as info:
        campaign(sc, ["lp", "pinv"], runs=10, chunk_size=4, controller=_CtrlC(65), progress=False)
    part = info.value.partial
    assert isinstance(info.value, KeyboardInterrupt)
    assert not part.complete and part.requested == 10
    # 6 runs finished (60 calls); the 7th was cut: every finished one is kept, in order
    assert [r.index for r in part.runs] == [0, 1, 2, 3, 4, 5]
    assert [s["runs"] for s in part.summary] == [6, 0]


@pytest.mark.parametrize("fmt", ["json", "csv", "table"])
def test_interrupted_campaign_writes_what_finished_marked_incomplete(
    tmp_path, capsys, monkeypatch, fmt
):
    from thrustalloc.cli.simulate_campaign import INCOMPLETE_CSV, INTERRUPTED

    calls = {"n": 0}
    real = PDCONTROLLER.__call__

    def press_at_35(self, state, t):
        calls["n"] += 1
        if calls["n"] == 35:
            raise KeyboardInterrupt
        return real(self, state, t)

    monkeypatch.setattr(PDCONTROLLER, "__call__", press_at_35)
    path = _write(tmp_path, "duration = 1.0\n")
    out = tmp_path / f"out.{fmt}"
    argv = ["simulate", path, "--runs", "5", "--allocators", "lp", "--quiet"]
    assert main([str(a) for a in [*argv, "--format", fmt, "--output", out]]) == INTERRUPTED
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "interrupted" in err and "lp 3 of 5" in err and str(out) in err
    text = out.read_text()
    if fmt == "json":
        doc = json.loads(text)
        assert doc["complete"] is False and doc["runs_requested"] == 5
        assert [r["run"] for r in doc["runs"]] == [0, 1, 2]
    elif fmt == "csv":
        lines = text.strip().splitlines()
        assert len(lines) == 1 + 3 + 1 and lines[-1].startswith(INCOMPLETE_CSV)
    else:
        assert text.startswith("INCOMPLETE (interrupted)") and "lp 3 of 5" in text
    assert not list(tmp_path.glob("*.partial"))


def _session_processes(sid):
    """Processes of session ``sid`` that are still alive (not zombies)."""
    alive = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                fields = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] != "Z":
                alive.append(int(d))
    return alive


def _cpu_seconds(pids):
    total = 0.0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("scheduler", [None, "local:2"])
def test_ctrl_c_at_the_terminal_stops_cleanly_and_keeps_what_finished(tmp_path, scheduler):
    if scheduler is not None:
        pytest.importorskip("distributed", reason="the cluster case needs Dask")
    path = _write(tmp_path, "duration = 20.0\n")
    out = tmp_path / "out.json"
    argv = [sys.executable, "-m", "thrustalloc", "simulate", str(path), "--runs", "200"]
    argv += ["--allocators", "lp,pinv", "--quiet", "--format", "json", "--output", str(out)]
    argv += ["--chunk-size", "1"] + (["--scheduler", scheduler] if scheduler else [])
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        # past start-up (about 2 s of CPU per process) and into the runs
        need = 4.0 if scheduler is None else 10.0
        deadline = time.monotonic() + 180
        while _cpu_seconds(_session_processes(proc.pid)) < need:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the campaign did not start"
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: every process of the group
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "interrupted" in err and "marked incomplete" in err
    doc = json.loads(out.read_text())
    assert doc["complete"] is False and doc["runs_requested"] == 200
    assert 1 <= len(doc["runs"]) < 400
    deadline = time.monotonic() + 15
    while _session_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _session_processes(proc.pid) == []  # no worker left


# ---------------------------------------------------------------------- no home
def test_simulate_writes_nothing_but_its_output_without_a_home(tmp_path):
    pytest.importorskip("matplotlib", reason="the --plot case needs matplotlib")
    work = tmp_path / "work"
    work.mkdir()
    path = _write(tmp_path, "duration = 1.0\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("XDG_", "MPL"))}
    env["HOME"] = "/proc/no-home"  # neither writable nor creatable, even by root
    command = [sys.executable, "-m", "thrustalloc", "simulate", str(path), "--allocators", "lp"]
    for extra in (["--plot", "fig.png"], ["--runs", "2", "--quiet"]):
        done = subprocess.run(
            [*command, "--output", "out.txt", *extra],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert done.returncode == 0, done.stderr
        assert done.stderr == ""
        written = sorted(p.name for p in work.iterdir())
        assert written == sorted(["out.txt", *[e for e in extra if e.endswith(".png")]]), written
        for p in work.iterdir():
            p.unlink()

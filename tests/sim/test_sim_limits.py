"""``thrustalloc simulate``: sizes, numbers, files and schedulers refused before any work.

Every case is a class of input: a size that would exhaust memory or time, a number that
would overflow, a file that is not a readable regular file, an address where no Dask
scheduler answers. Each must give one line, exit code 2 and no traceback, before any
run starts (the run functions are replaced by ones that fail the test if called).
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import re
import resource
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.schedulers import CONNECT_TIMEOUT
from thrustalloc.sim import default_scenario, load_scenario
from thrustalloc.sim.campaigns import MAX_RUNS, campaign
from thrustalloc.sim.scenario import (
    MAX_CONTROL_STEPS,
    MAX_MAGNITUDE,
    MAX_RECORD_BYTES,
    MIN_TIME_STEP,
)

CAMPAIGN = importlib.import_module("thrustalloc.sim.campaigns")


def no_work(monkeypatch):
    """Make the first piece of work (building an allocator, a run) fail the test."""

    def boom(*_a, **_k):
        raise AssertionError("work started before the input was checked")

    monkeypatch.setattr("thrustalloc.sim.simulation.run", boom)
    monkeypatch.setattr("thrustalloc.sim.simulation.build", boom)
    monkeypatch.setattr(CAMPAIGN, "build", boom)
    monkeypatch.setattr(CAMPAIGN, "imap_chunks", boom)


def one_line(capsys, argv, *fragments, code=2):
    start = time.perf_counter()
    got = main([str(a) for a in argv])
    seconds = time.perf_counter() - start
    out, err = capsys.readouterr()
    assert got == code, (argv, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])
    return lines[0], seconds


def scenario(tmp_path: Path, text: str, name: str = "sc.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# ---------------------------------------------------------------------- sizes
SIZES = [
    ("duration = 1e8", "MAX_CONTROL_STEPS"),
    ("duration = 1e300", "MAX_CONTROL_STEPS"),
    (f"duration = {MAX_CONTROL_STEPS * 0.1 + 0.1:.1f}", "MAX_CONTROL_STEPS"),
    ("duration = 1.0\ncontrol_period = 1e-300\ndynamics_step = 1e-300", "MIN_TIME_STEP"),
    ("duration = 1e-299\ncontrol_period = 1e-300\ndynamics_step = 1e-300", "MIN_TIME_STEP"),
    ("duration = 1.0\ndynamics_step = 1e-12", "MIN_TIME_STEP"),
    ("duration = 600.0\ndynamics_step = 2e-6", "MAX_DYNAMICS_STEPS"),
    ("duration = 1e5\ncontrol_period = 0.1\ndynamics_step = 0.0005", "MAX_DYNAMICS_STEPS"),
    (f"duration = {10**400}", "finite number"),
    ("duration = 1.0\n[controller]\nattitude_bandwidth = 1e300", "Nyquist"),
    ("duration = 1.0\n[controller]\nposition_bandwidth = 40.0", "Nyquist"),
    ("duration = 1.0\n[controller]\nattitude_damping = 1e300", "MAX_DAMPING"),
    ("duration = 1.0\n[plant]\nmass = 1e-300", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[plant]\nmass = 1e300", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[plant]\ninertia = [1e300, 1e300, 1e300]", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[plant]\ncom = [1e300, 0, 0]", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[initial]\nposition = [1e300, 0, 0]", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[initial]\nvelocity = [0, -1e300, 0]", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[initial]\nrate = [0, 0, 1e300]", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[target]\nposition = [1e300, 0, 0]", "MAX_MAGNITUDE"),
    ("duration = 1.0\n[dispersions]\nattitude_deg = 1e300", "above the limit"),
    ("duration = 1.0\n[dispersions]\nthrust_scale = 1e300", "above the limit"),
]


@pytest.mark.parametrize("text, fragment", SIZES)
def test_sizes_and_numbers_out_of_bounds_stop_before_any_work(
    tmp_path, capsys, monkeypatch, text, fragment
):
    path = scenario(tmp_path, text + "\n")
    no_work(monkeypatch)
    for extra in ([], ["--runs", "2", "--quiet"]):
        one_line(capsys, ["simulate", path, *extra], str(path), fragment)


def test_limits_are_of_the_scenario_in_python_too():
    with pytest.raises(ta.ConfigError, match="MAX_CONTROL_STEPS"):
        default_scenario(duration=1e8)
    with pytest.raises(ta.ConfigError, match="MIN_TIME_STEP"):
        default_scenario(duration=1.0, control_period=MIN_TIME_STEP / 2)
    with pytest.raises(ta.ConfigError, match="MAX_DYNAMICS_STEPS"):
        default_scenario(duration=600.0, dynamics_step=3e-6)  # 2e8 steps
    with pytest.raises(ta.ConfigError, match="MAX_MAGNITUDE"):
        default_scenario(target_position=[0, 0, 10 * MAX_MAGNITUDE])
    # a layout of many thrusters makes a long run's record too large
    many = ta.ThrusterConfig(
        names=tuple(f"R{i}" for i in range(1024)),
        positions=[[0.1 * (i % 7), 0.1 * (i % 5), 0.1 * (i % 3)] for i in range(1024)],
        directions=[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0]] * 256,
        f_max=1.0,
    )
    steps = MAX_RECORD_BYTES // (8 * (13 + 6 + 3 * 1024 + 2)) + 10
    with pytest.raises(ta.ConfigError, match="MAX_RECORD_BYTES"):
        default_scenario(layout=many, duration=steps * 0.1)
    # the default manoeuvre is far inside every limit
    assert default_scenario().steps == 6000


def test_an_overflowing_run_stops_in_one_line_without_warnings(tmp_path, capsys):
    # finite inputs whose motion overflows floating point (a rate of 1e99 rad/s): the
    # first non-finite wrench stops the run, with no RuntimeWarning (errors here)
    path = scenario(tmp_path, "duration = 2.0\n[initial]\nrate = [1e99, 0, 0]\n")
    one_line(capsys, ["simulate", path, "--allocators", "lp"], "wrench not finite")


def test_a_huge_rotation_axis_is_a_direction(tmp_path):
    path = scenario(
        tmp_path,
        "duration = 1.0\n[target]\nattitude = {axis = [1e300, 0, 1e300], angle_deg = 90}\n",
    )
    small = scenario(
        tmp_path,
        "duration = 1.0\n[target]\nattitude = {axis = [1e-320, 0, 1e-320], angle_deg = 90}\n",
        "small.toml",
    )
    plain = scenario(
        tmp_path,
        "duration = 1.0\n[target]\nattitude = {axis = [1, 0, 1], angle_deg = 90}\n",
        "p.toml",
    )
    ref = load_scenario(plain).target_attitude
    for p in (path, small):
        assert load_scenario(p).target_attitude.tolist() == pytest.approx(ref.tolist(), abs=1e-15)


# ---------------------------------------------------------------------- runs and counts
@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["--runs", "1000000000000"], "MAX_RUNS"),
        (["--runs", str(MAX_RUNS + 1)], "MAX_RUNS"),
        (["--runs", "1" + "0" * 5000], "digits"),
        (["--runs", "²"], "positive integer"),
        (["--runs", "2", "--seed", "1" + "0" * 5000], "digits"),
        (["--runs", "2", "--chunk-size", "٣"], "positive integer"),
        (["--runs", "2", "--scheduler", "local:1000000"], "local workers"),
    ],
)
def test_counts_out_of_bounds_stop_before_any_work(capsys, monkeypatch, extra, fragment):
    no_work(monkeypatch)
    one_line(capsys, ["simulate", *extra], fragment)


def test_a_campaign_draws_its_chunks_lazily(monkeypatch):
    seen = {}

    def fake_imap(_fn, chunks, **_kwargs):
        seen["lazy"] = not hasattr(chunks, "__len__") and iter(chunks) is chunks
        seen["first"] = [next(chunks) for _ in range(2)]
        return iter(())

    monkeypatch.setattr(CAMPAIGN, "imap_chunks", fake_imap)
    c = campaign(default_scenario(duration=1.0), ["lp"], runs=MAX_RUNS, chunk_size=3)
    assert seen["lazy"] is True
    assert [(name, list(r)) for name, r in seen["first"]] == [("lp", [0, 1, 2]), ("lp", [3, 4, 5])]
    assert c.runs == () and c.complete
    with pytest.raises(ta.OptionError, match="MAX_RUNS"):
        campaign(default_scenario(duration=1.0), ["lp"], runs=10**12)


def test_every_allocator_is_built_before_the_first_run(monkeypatch):
    runs = []
    monkeypatch.setattr("thrustalloc.sim.simulation.run", lambda *a, **_k: runs.append(a))
    with pytest.raises(ta.OptionError, match="max_rate"):
        ta.simulate(default_scenario(duration=1.0), ["qp", "lp"], options={"lp": {"max_rate": -1}})
    assert runs == []


# ---------------------------------------------------------------------- files
def _deny_reads(monkeypatch, path):
    """A file the reader may not open (chmod 000 does not stop root)."""
    real_open, real_os_open = open, os.open

    def deny(real):
        def fake(file, *args, **kwargs):
            if os.fspath(file) == os.fspath(path):
                raise PermissionError(13, "Permission denied", os.fspath(path))
            return real(file, *args, **kwargs)

        return fake

    monkeypatch.setattr("builtins.open", deny(real_open))
    monkeypatch.setattr("io.open", deny(real_open))
    monkeypatch.setattr("os.open", deny(real_os_open))


def test_unreadable_scenario_is_one_line(tmp_path, capsys, monkeypatch):
    path = scenario(tmp_path, "duration = 1.0\n")
    path.chmod(0)
    try:
        _deny_reads(monkeypatch, path)
        one_line(capsys, ["simulate", path], str(path), "permission denied")
    finally:
        path.chmod(0o644)


@pytest.mark.parametrize("kind", ["directory", "huge", "binary"])
def test_scenario_that_is_not_a_small_regular_text_file(tmp_path, capsys, monkeypatch, kind):
    path = tmp_path / "sc.toml"
    if kind == "directory":
        path.mkdir()
        fragment = "is a directory"
    elif kind == "huge":
        path.write_text("# " + "x" * (2 * 1024 * 1024) + "\nduration = 1.0\n")
        fragment = "too large"
    else:
        path.write_bytes(b"duration = 1.0\n\x00\x01")
        fragment = "NUL byte"
    no_work(monkeypatch)
    one_line(capsys, ["simulate", path], str(path), fragment)


def _at_most_4_gib():
    resource.setrlimit(resource.RLIMIT_AS, (4 * 1024**3, 4 * 1024**3))


def test_a_fifo_or_device_as_scenario_or_layout_is_never_read(tmp_path):
    # in a child process, so that a reader that would block (a FIFO) or read without
    # end (/dev/zero) is stopped by the timeout
    fifo = tmp_path / "sc.toml"
    os.mkfifo(fifo)
    (tmp_path / "zero.toml").symlink_to("/dev/zero")
    os.mkfifo(tmp_path / "layout.toml")
    named = scenario(tmp_path, "layout = 'layout.toml'\nduration = 1.0\n", "named.toml")
    for path in (fifo, tmp_path / "zero.toml", named):
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "thrustalloc", "simulate", str(path)],
            capture_output=True,
            text=True,
            timeout=30,
            preexec_fn=_at_most_4_gib,  # a reader of /dev/zero stops, not the machine
        )
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert "not a regular file" in done.stderr
        assert time.perf_counter() - start < 30


def test_mistyped_backend_in_the_scenario_names_the_file(tmp_path, capsys, monkeypatch):
    path = scenario(tmp_path, "duration = 1.0\n[options.lp]\nbackend = 'higs'\n")
    no_work(monkeypatch)
    for extra in ([], ["--runs", "2"]):
        one_line(capsys, ["simulate", path, *extra], f"{path}: options.lp: backend", "'higs'")
    with pytest.raises(ta.BackendNotFound, match=f"^{path}: options.lp: backend"):
        load_scenario(path)
    # a backend mistyped on the command line is not blamed on the file
    good = scenario(tmp_path, "duration = 1.0\n", "good.toml")
    line, _ = one_line(capsys, ["simulate", good, "--backend", "higs"], "'higs'")
    assert str(good) not in line


# ---------------------------------------------------------------------- schedulers
class Listener:
    """A loopback TCP server on a thread: ``mode`` says what it does with a connection."""

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.stop = threading.Event()
        self.conns: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        replies = {
            "http": b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello",
            "proxy": b"HTTP/1.1 407 Proxy Authentication Required\r\nContent-Length: 0\r\n\r\n",
            "small-frame-then-silence": (40).to_bytes(8, "little"),
            "garbage": bytes(range(256)) * 4,
        }
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.mode in replies:
                with contextlib.suppress(OSError):
                    conn.sendall(replies[self.mode])
            if self.mode == "close":
                conn.close()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.fixture
def listener(request) -> Iterator[Listener]:
    server = Listener(request.param)
    yield server
    server.close()


@pytest.mark.parametrize(
    "listener",
    ["silent", "http", "proxy", "small-frame-then-silence", "garbage", "close"],
    indirect=True,
)
def test_scheduler_that_is_no_dask_scheduler_is_one_line_within_the_timeout(
    capsys, monkeypatch, listener
):
    pytest.importorskip("distributed", reason="the handshake check needs Dask")
    import distributed  # noqa: F401  (imported before the clock starts)

    no_work(monkeypatch)
    line, seconds = one_line(
        capsys, ["simulate", "--runs", "2", "--scheduler", listener.address], listener.address
    )
    assert "Dask" in line
    assert seconds < CONNECT_TIMEOUT + 2.0, seconds


def test_closed_port_is_one_line(capsys, monkeypatch):
    from conftest import free_port

    no_work(monkeypatch)
    address = f"tcp://127.0.0.1:{free_port()}"
    one_line(
        capsys, ["simulate", "--runs", "2", "--scheduler", address], address, "does not answer"
    )


@pytest.mark.parametrize("scheduler", ["local", "local:2", "tcp://127.0.0.1:8786"])
def test_scheduler_without_dask_names_the_extra(capsys, monkeypatch, scheduler):
    for name in ("distributed", "dask"):
        monkeypatch.setitem(sys.modules, name, None)  # as if not installed
    no_work(monkeypatch)
    one_line(
        capsys,
        ["simulate", "--runs", "2", "--scheduler", scheduler],
        f"scheduler {scheduler}",
        'pip install "thrustalloc[dask]"',
    )
    one_line(capsys, ["cdop", "--sizes", "7", "--scheduler", scheduler], "thrustalloc[dask]")


# ---------------------------------------------------------------------- the docs page
ROOT = Path(__file__).resolve().parents[2]


def _stress_sim():
    spec = importlib.util.spec_from_file_location(
        "stress_sim", ROOT / "benchmarks" / "stress_sim.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _cells(line):
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]


@pytest.mark.skipif(not Path("/proc/self/mem").exists(), reason="the corpus needs Linux /proc")
def test_the_reliability_page_shows_the_corpus_as_it_runs():
    pytest.importorskip("distributed", reason="the scheduler cases need Dask")
    corpus = _stress_sim()
    page = (ROOT / "docs" / "guide" / "reliability.md").read_text(encoding="utf-8")
    section = page.split(corpus.BEGIN, 1)[1].split(corpus.END, 1)[0]
    cases = corpus.cases()
    classes = {c.cls for c in cases}
    rows = {}
    for line in section.splitlines():
        cells = _cells(line)
        if len(cells) == 6 and cells[0] in classes:
            rows[(cells[0], cells[1])] = cells
    assert set(rows) == {(c.cls, c.name) for c in cases}  # the page is of this corpus
    assert f"{len(cases)} of {len(cases)} cases" in section
    for case in cases:
        cells = rows[(case.cls, case.name)]
        assert cells[2:4] == ["2", "1"] and "(fails)" not in cells[5], cells
        if case.server in ("silent", "frame"):
            continue  # 5 s each to run; the handshake tests above run them
        result = corpus.run_case(case)
        assert result.ok, (case, result.err, result.seconds)
        shown = result.line.replace("thrustalloc simulate: error: ", "")
        if case.cls == "scheduler":  # the detail after the address quotes the server
            assert cells[5].split(" (")[0] == shown.split(" (")[0], (cells[5], shown)
        else:
            assert cells[5] == shown, (cells[5], shown)
    # the Ctrl-C rows: exit 130, runs kept, nothing left
    ctrl = [
        _cells(x) for x in section.splitlines() if x.startswith(("| in-process", "| LocalCluster"))
    ]
    assert len(ctrl) == 2
    for cells in ctrl:
        assert cells[1] == "130" and int(cells[2]) >= 1 and cells[3] == "false" and cells[5] == "0"

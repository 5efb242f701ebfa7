"""The simulator's corpus of bad scenarios, counts, outputs and schedulers, and Ctrl-C.

Every case is one ``thrustalloc simulate`` command that must be refused: one line on
standard error, no traceback, exit code 2, within 5 s of the command's own time
(measured around ``main()`` in this process, after the package and Dask are imported:
the interpreter's start-up, about a second, comes on top). The cases are classes of
input, one or more examples of each: files that are not readable regular text files,
sizes and numbers beyond the documented limits, counts, outputs onto inputs or into
folders that take no file, and addresses where no Dask scheduler answers (loopback
servers on threads of this process). Then Ctrl-C, sent to a campaign of 200 runs per
allocator in a child process (in-process runs and a 2-worker LocalCluster): it must
exit with code 130 and one line, keep the finished runs in ``--output`` marked
incomplete, and leave no process behind.

Run: ``python benchmarks/stress_sim.py [--no-interrupt] [--write-docs docs/guide/reliability.md]``;
``python benchmarks/stress.py --sim`` runs it too. Exit code 1 when a case fails.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

#: Seconds a refusal may take (the command's own time).
LIMIT_S = 5.0
#: Marks of the generated section of the docs page.
BEGIN, END = "<!-- stress_sim: begin -->", "<!-- stress_sim: end -->"
PAGE_TITLE = "# Reliability\n\nWhat thrustalloc does with input that is wrong, and with Ctrl-C.\n"

GOOD = "duration = 1.0\n"


@dataclass(frozen=True)
class Case:
    """One refused command: ``files`` are made in a fresh folder, then ``argv`` runs there."""

    cls: str
    name: str
    argv: tuple[str, ...]
    files: Callable[[Path], None] = lambda _d: None
    server: str | None = None  # a loopback server's mode; "{addr}" in argv is its address
    no_dask: bool = False  # run as if Dask were not installed


def _text(name: str, text: str) -> Callable[[Path], None]:
    return lambda d: (d / name).write_text(text, encoding="utf-8")


def _bytes(name: str, data: bytes) -> Callable[[Path], None]:
    return lambda d: (d / name).write_bytes(data)


def _fifo(name: str) -> Callable[[Path], None]:
    return lambda d: os.mkfifo(d / name)


def _link(name: str, target: str) -> Callable[[Path], None]:
    return lambda d: (d / name).symlink_to(target)


def _all(*makers: Callable[[Path], None]) -> Callable[[Path], None]:
    def make(d: Path) -> None:
        for m in makers:
            m(d)

    return make


def _layout(name: str, n: int) -> Callable[[Path], None]:
    def make(d: Path) -> None:
        import thrustalloc as ta

        dirs = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]
        cfg = ta.ThrusterConfig(
            names=tuple(f"R{i}" for i in range(n)),
            positions=[[0.1 * (i % 7), 0.1 * (i % 5), 0.1 * (i % 3)] for i in range(n)],
            directions=[dirs[i % 6] for i in range(n)],
            f_max=1.0,
        )
        ta.save_config(cfg, d / name)

    return make


def cases() -> list[Case]:
    """The corpus, class by class."""
    sc = ("simulate", "sc.toml")
    files = [
        Case("file", "no such file", ("simulate", "missing.toml")),
        Case("file", "a directory", ("simulate", "dir.toml"), lambda d: (d / "dir.toml").mkdir()),
        Case("file", "a FIFO", ("simulate", "fifo.toml"), _fifo("fifo.toml")),
        Case(
            "file",
            "a device (/dev/zero)",
            ("simulate", "zero.toml"),
            _link("zero.toml", "/dev/zero"),
        ),
        Case(
            "file",
            "unreadable (/proc/self/mem)",
            ("simulate", "mem.toml"),
            _link("mem.toml", "/proc/self/mem"),
        ),
        Case("file", "2 MiB", sc, _text("sc.toml", "#" + "x" * 2**21 + "\n" + GOOD)),
        Case("file", "NUL bytes", sc, _bytes("sc.toml", b"duration = 1.0\n\x00")),
        Case("file", "not UTF-8", sc, _bytes("sc.toml", b"name = '\xff'\n")),
        Case("file", "not TOML", sc, _text("sc.toml", "duration = [\n")),
        Case("file", "not .toml", ("simulate", "sc.yaml"), _text("sc.yaml", GOOD)),
        Case(
            "file",
            "its layout a FIFO",
            sc,
            _all(_text("sc.toml", "layout = 'lay.toml'\n" + GOOD), _fifo("lay.toml")),
        ),
    ]
    sizes = [
        ("duration 1e8 s", "duration = 1e8\n"),
        ("duration 1e300 s", "duration = 1e300\n"),
        ("duration 10^400 s", f"duration = {10**400}\n"),
        (
            "control_period 1e-300 s",
            "duration = 1.0\ncontrol_period = 1e-300\ndynamics_step = 1e-300\n",
        ),
        ("dynamics_step 1e-12 s", "duration = 1.0\ndynamics_step = 1e-12\n"),
        ("dynamics_step 2e-6 s (3e8 RK4 steps)", "duration = 600.0\ndynamics_step = 2e-6\n"),
        ("attitude_bandwidth 1e300", "duration = 1.0\n[controller]\nattitude_bandwidth = 1e300\n"),
        ("position_damping 1e300", "duration = 1.0\n[controller]\nposition_damping = 1e300\n"),
        ("mass 1e-300 kg", "duration = 1.0\n[plant]\nmass = 1e-300\n"),
        ("inertia 1e300", "duration = 1.0\n[plant]\ninertia = [1e300, 1e300, 1e300]\n"),
        ("initial rate 1e300 rad/s", "duration = 1.0\n[initial]\nrate = [1e300, 0, 0]\n"),
        ("target 1e300 m away", "duration = 1.0\n[target]\nposition = [1e300, 0, 0]\n"),
        ("[options.lp] backend 'higs'", "duration = 1.0\n[options.lp]\nbackend = 'higs'\n"),
    ]
    numbers = [Case("size or number", name, sc, _text("sc.toml", text)) for name, text in sizes]
    numbers.append(
        Case(
            "size or number",
            "record of 1,024 thrusters x 10^6 steps",
            sc,
            _all(
                _text("sc.toml", "layout = 'big.toml'\nduration = 1e5\n"),
                _layout("big.toml", 1024),
            ),
        )
    )
    numbers.append(
        Case(
            "size or number",
            "dispersion attitude_deg 1e300",
            (*sc, "--runs", "2"),
            _text("sc.toml", GOOD + "[dispersions]\nattitude_deg = 1e300\n"),
        )
    )
    counts = [
        Case("count", "--runs 10^12", ("simulate", "--runs", "1000000000000")),
        Case("count", "--runs of 5,000 digits", ("simulate", "--runs", "1" + "0" * 4999)),
        Case("count", "--seed of 5,000 digits", ("simulate", "--runs", "2", "--seed", "9" * 5000)),
        Case(
            "count",
            "--scheduler local:1000000",
            ("simulate", "--runs", "2", "--scheduler", "local:1000000"),
        ),
    ]
    lay = _all(
        _text("sc.toml", "layout = 'lay.toml'\n" + GOOD),
        _layout("lay.toml", 16),
        _link("ln.toml", "sc.toml"),
    )
    outputs = [
        Case("output", "--output the scenario", (*sc, "--output", "sc.toml"), lay),
        Case(
            "output",
            "--output the scenario, --runs 2",
            (*sc, "--runs", "2", "--output", "./sc.toml"),
            lay,
        ),
        Case("output", "--output the scenario's layout", (*sc, "--output", "lay.toml"), lay),
        Case("output", "--output a link to the scenario", (*sc, "--output", "ln.toml"), lay),
        Case("output", "--output into /proc", (*sc, "--output", "/proc/out.json"), lay),
        Case("output", "--plot into /proc", (*sc, "--plot", "/proc/fig.png"), lay),
        Case("output", "--output into a missing folder", (*sc, "--output", "no/out.json"), lay),
    ]
    run2 = ("simulate", "--runs", "2", "--scheduler")
    schedulers = [
        Case("scheduler", "closed port", (*run2, "{addr}"), server="closed"),
        Case("scheduler", "accepts, never speaks", (*run2, "{addr}"), server="silent"),
        Case("scheduler", "HTTP server", (*run2, "{addr}"), server="http"),
        Case("scheduler", "proxy answer (407)", (*run2, "{addr}"), server="proxy"),
        Case("scheduler", "random bytes", (*run2, "{addr}"), server="garbage"),
        Case("scheduler", "a small frame, then silence", (*run2, "{addr}"), server="frame"),
        Case("scheduler", "accepts and closes", (*run2, "{addr}"), server="close"),
        Case("scheduler", "local without Dask", (*run2, "local"), no_dask=True),
        Case("scheduler", "address without Dask", (*run2, "tcp://127.0.0.1:8786"), no_dask=True),
    ]
    return files + numbers + counts + outputs + schedulers


# ---------------------------------------------------------------------- servers
_REPLIES = {
    "http": b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello",
    "proxy": b"HTTP/1.1 407 Proxy Authentication Required\r\nContent-Length: 0\r\n\r\n",
    "garbage": bytes(range(256)) * 4,
    "frame": (40).to_bytes(8, "little"),
}


@contextlib.contextmanager
def server(mode: str) -> Iterator[str]:
    """A loopback TCP server on a thread for the case's life; yields its address."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    address = f"tcp://127.0.0.1:{sock.getsockname()[1]}"
    if mode == "closed":
        sock.close()  # the port is free: nothing listens
        yield address
        return
    sock.listen(8)
    sock.settimeout(0.1)
    stop = threading.Event()
    conns: list[socket.socket] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:
                continue
            conns.append(conn)
            with contextlib.suppress(OSError):
                if mode in _REPLIES:
                    conn.sendall(_REPLIES[mode])
                if mode == "close":
                    conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield address
    finally:
        stop.set()
        thread.join(2)
        for c in conns:
            c.close()
        sock.close()


@contextlib.contextmanager
def without_dask() -> Iterator[None]:
    saved = {k: sys.modules.get(k) for k in ("distributed", "dask")}
    sys.modules.update(dict.fromkeys(saved))  # None: "not installed" to importlib
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


# ---------------------------------------------------------------------- running
@dataclass(frozen=True)
class Result:
    """What a case did: exit code, standard error, seconds; ``ok`` if as promised."""

    case: Case
    code: int | None
    err: str
    seconds: float

    @property
    def line(self) -> str:
        """The first line of standard error, with a server's port as PORT."""
        first = self.err.strip().splitlines()[0] if self.err.strip() else ""
        return re.sub(r"127\.0\.0\.1:\d+", "127.0.0.1:PORT", first)

    @property
    def ok(self) -> bool:
        lines = self.err.strip().splitlines()
        return (
            self.code == 2
            and len(lines) == 1
            and "Traceback" not in self.err
            and self.seconds <= LIMIT_S
        )


def run_case(case: Case) -> Result:
    """Run one case in a fresh temporary folder (the working folder meanwhile)."""
    from thrustalloc.cli import main

    here = Path.cwd()
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        work = Path(tmp)
        case.files(work)
        argv = list(case.argv)
        if case.server is not None:
            address = stack.enter_context(server(case.server))
            argv = [a.replace("{addr}", address) for a in argv]
        if case.no_dask:
            stack.enter_context(without_dask())
        err = io.StringIO()
        os.chdir(work)
        try:
            start = time.perf_counter()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code: int | None = main(argv)
                except SystemExit as exc:
                    code = int(exc.code or 0)
                except Exception as exc:  # a traceback: the case fails
                    code = None
                    err.write(f"Traceback (uncaught {type(exc).__name__}: {exc})\n")
            seconds = time.perf_counter() - start
        finally:
            os.chdir(here)
        return Result(case, code, err.getvalue(), seconds)


# ---------------------------------------------------------------------- Ctrl-C
def _session(sid: int) -> list[int]:
    alive = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                f = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(f[3]) == sid and f[0] != "Z":
                alive.append(int(d))
    return alive


def _cpu(pids: list[int]) -> float:
    total = 0.0
    for pid in pids:
        with contextlib.suppress(OSError):
            f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    return total


@dataclass(frozen=True)
class Interrupt:
    """A campaign interrupted with Ctrl-C at the terminal (the whole process group)."""

    where: str
    code: int | None
    err: str
    kept: int
    complete: object
    stop_s: float
    left: int

    @property
    def ok(self) -> bool:
        return (
            self.code == 130
            and len(self.err.strip().splitlines()) == 1
            and "Traceback" not in self.err
            and self.kept >= 1
            and self.complete is False
            and self.left == 0
        )


def interrupt(scheduler: str | None) -> Interrupt:
    """Ctrl-C to ``simulate --runs 200`` once it is into its runs; what was kept."""
    import json

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "sc.toml").write_text("duration = 20.0\n")
        argv = [sys.executable, "-m", "thrustalloc", "simulate", "sc.toml", "--runs", "200"]
        argv += ["--allocators", "lp,pinv", "--quiet", "--format", "json", "--output", "out.json"]
        argv += ["--chunk-size", "1"] + (["--scheduler", scheduler] if scheduler else [])
        proc = subprocess.Popen(
            argv,
            cwd=work,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        need = 4.0 if scheduler is None else 10.0  # CPU seconds: past start-up, into runs
        deadline = time.monotonic() + 180
        while _cpu(_session(proc.pid)) < need and proc.poll() is None:
            if time.monotonic() > deadline:
                break
            time.sleep(0.2)
        sent = time.monotonic()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        stop = time.monotonic() - sent
        end = time.monotonic() + 15
        while _session(proc.pid) and time.monotonic() < end:
            time.sleep(0.2)
        try:
            doc = json.loads((work / "out.json").read_text())
            kept, complete = len(doc["runs"]), doc["complete"]
        except (OSError, ValueError, KeyError):
            kept, complete = 0, None
        where = "in-process" if scheduler is None else f"LocalCluster ({scheduler})"
        return Interrupt(
            where, proc.returncode, err, kept, complete, stop, len(_session(proc.pid))
        )


# ---------------------------------------------------------------------- report
def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def section(results: list[Result], interrupts: list[Interrupt], startup_s: float) -> str:
    """The docs section (MyST Markdown) of a run of the corpus."""
    from thrustalloc.schedulers import CONNECT_TIMEOUT
    from thrustalloc.sim.campaigns import MAX_RUNS
    from thrustalloc.sim.scenario import (
        MAX_CONTROL_STEPS,
        MAX_DAMPING,
        MAX_DYNAMICS_STEPS,
        MAX_MAGNITUDE,
        MAX_RECORD_BYTES,
        MIN_TIME_STEP,
    )

    passed = sum(r.ok for r in results)
    out = [
        BEGIN,
        "## The simulator: bad scenarios, counts, outputs and schedulers",
        "",
        "`thrustalloc simulate` checks everything it is given before any run: a mistake is "
        "one line on standard error naming the file, the item and the fix, and exit code 2. "
        "The limits it holds a scenario to (`thrustalloc.sim.scenario_limits`, "
        "`thrustalloc.sim.campaigns`, `thrustalloc.schedulers`):",
        "",
        "| limit | value | why |",
        "|---|---|---|",
        f"| `MIN_TIME_STEP` | {MIN_TIME_STEP:g} s | shortest control period and dynamics step |",
        f"| `MAX_CONTROL_STEPS` | {MAX_CONTROL_STEPS:,} | control steps in one run "
        "(27.8 h at 10 Hz) |",
        f"| `MAX_DYNAMICS_STEPS` | {MAX_DYNAMICS_STEPS:,} | RK4 steps in one run "
        "(about half a minute) |",
        f"| `MAX_RECORD_BYTES` | {MAX_RECORD_BYTES / 1024**3:g} GiB | the record of one run |",
        "| bandwidth | π / control_period | the Nyquist frequency: no sampled loop is faster |",
        f"| `MAX_DAMPING` | {MAX_DAMPING:g} | damping ratio of a loop |",
        f"| `MAX_MAGNITUDE` | {MAX_MAGNITUDE:g} | mass, inertia, positions, speeds, rates, thrust "
        "scale (and 1 / it for mass and inertia): no product overflows |",
        f"| `MAX_RUNS` | {MAX_RUNS:,} | runs per allocator of a campaign "
        "(chunks are drawn lazily) |",
        f"| `CONNECT_TIMEOUT` | {CONNECT_TIMEOUT:g} s | a scheduler address in all: TCP, "
        "Dask's handshake, its `identity` answer |",
        "",
        "A scenario or layout file is read only if it is a regular file of at most 1 MiB "
        "(a layout 512 kiB) of UTF-8 text, opened without blocking: a FIFO or a device is "
        "refused, never read. `--output` and `--plot` may not name an input (compared by "
        "resolved path and by `samefile`: links count), and their folder must take a new file "
        "(tried, not judged from permission bits). Every case below was run by "
        "`python benchmarks/stress_sim.py` in a fresh folder; the seconds are the command's "
        f"own (the interpreter's start-up, {startup_s:.1f} s here, comes on top).",
        "",
        f"{passed} of {len(results)} cases: one line, exit code 2, within {LIMIT_S:g} s.",
        "",
        "| class | case | exit | lines | s | the line |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        lines = len(r.err.strip().splitlines())
        msg = r.line.replace("thrustalloc simulate: error: ", "")
        out.append(
            f"| {r.case.cls} | {_md_cell(r.case.name)} | {r.code} | {lines} | {r.seconds:.2f} | "
            f"{_md_cell(msg)}{'' if r.ok else ' **(fails)**'} |"
        )
    out += [
        "",
        "### Ctrl-C",
        "",
        "Interrupted, a campaign stops its runs, shuts down a cluster it started (its workers "
        "never see the Ctrl-C: they are started with `SIGINT` blocked, and print nothing), "
        "writes the runs that finished where the complete campaign would have gone, marked "
        "incomplete, says so in one line and exits with code 130. The marks: JSON has "
        '`"complete": false` and `"runs_requested"`; CSV ends with a line that starts with '
        "`# incomplete (interrupted):`; the table starts with `INCOMPLETE (interrupted)`. "
        "In-process every finished run is kept; on Dask every finished chunk. From Python, "
        "`thrustalloc.sim.campaign` raises `thrustalloc.interrupts.Interrupted` (a "
        "`KeyboardInterrupt`) whose `partial` is the `Campaign` of the finished runs, with "
        "`complete=False`.",
        "",
    ]
    if interrupts:
        out += [
            "Ctrl-C sent to the process group of `simulate --runs 200 --allocators lp,pinv` "
            "(20 s runs, chunks of 1) once it was into its runs:",
            "",
            "| where | exit | runs kept | complete | stopped in s | processes left | the line |",
            "|---|---|---|---|---|---|---|",
        ]
        for i in interrupts:
            line = i.err.strip().splitlines()[0] if i.err.strip() else ""
            out.append(
                f"| {i.where} | {i.code} | {i.kept} | {str(i.complete).lower()} | "
                f"{i.stop_s:.1f} | {i.left} | {_md_cell(line)}{'' if i.ok else ' **(fails)**'} |"
            )
        out.append("")
    out.append(END)
    return "\n".join(out) + "\n"


def write_docs(path: Path, text: str) -> None:
    """Put ``text`` between the marks of the page (the rest of the page is kept)."""
    old = path.read_text(encoding="utf-8") if path.exists() else PAGE_TITLE
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + text.rstrip("\n") + rest.split(END, 1)[1]
    else:
        new = old.rstrip("\n") + "\n\n" + text
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(new, encoding="utf-8")


def startup_seconds() -> float:
    """Wall time of the quickest refusal as a fresh process (interpreter and imports)."""
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "thrustalloc", "simulate", "missing.toml"], capture_output=True
    )
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--no-interrupt", action="store_true", help="leave out the Ctrl-C runs")
    p.add_argument("--write-docs", type=Path, metavar="PAGE", help="write the docs section")
    args = p.parse_args(argv)
    with contextlib.suppress(ImportError):
        import distributed  # noqa: F401  (imported before the clocks start)
    import thrustalloc.cli  # noqa: F401

    results = []
    for case in cases():
        r = run_case(case)
        results.append(r)
        mark = "ok  " if r.ok else "FAIL"
        print(
            f"{mark} {r.case.cls:14} {r.case.name:40} exit {r.code} {r.seconds:5.2f} s  {r.line}"
        )
    interrupts = [] if args.no_interrupt else [interrupt(None), interrupt("local:2")]
    for i in interrupts:
        print(
            f"{'ok  ' if i.ok else 'FAIL'} Ctrl-C {i.where}: exit {i.code}, {i.kept} runs kept, "
            f"complete={i.complete}, stopped in {i.stop_s:.1f} s, {i.left} processes left; "
            f"{i.err.strip()}"
        )
    startup = startup_seconds()
    print(f"start-up of a fresh process (simulate missing.toml): {startup:.2f} s")
    failed = sum(not r.ok for r in results) + sum(not i.ok for i in interrupts)
    good = len(results) - sum(not r.ok for r in results)
    print(f"{good} of {len(results)} cases ok; {failed} failed")
    if args.write_docs:
        write_docs(args.write_docs, section(results, interrupts, startup))
        print(f"wrote {args.write_docs}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

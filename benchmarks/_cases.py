"""Shared by the layout-analysis benchmarks: random controllable layouts and measured runs.

Each measured run is a fresh Python process that runs one command of the ``thrustalloc``
command line in-process and reports its wall time and its own peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``), so cases do not share memory peaks.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import thrustalloc as ta

_CHILD = r"""
import json, resource, sys, time, contextlib, io, os
argv = json.loads(sys.argv[1])
from thrustalloc.cli import main
t0 = time.perf_counter()
with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
    code = main(argv)
elapsed = time.perf_counter() - t0
time.sleep(0.5)  # let worker processes of a local cluster be reaped
try:  # a local cluster's forkserver (parent of its workers) lives until it is stopped
    import psutil
    kids = psutil.Process().children()
    for kid in kids:
        kid.terminate()
    psutil.wait_procs(kids, timeout=10)
except ImportError:
    pass
me = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
print(json.dumps({"code": code, "seconds": elapsed, "peak_mb": me.ru_maxrss / 1024,
                  "cpu_s": cpu}))
"""


_FLOOR = r"""
import json, time
from thrustalloc.parallel import ChunkRunner  # a command has it before its work
t0 = time.perf_counter()
import distributed
t1 = time.perf_counter()
with ChunkRunner("local:2") as runner:
    runner.start()
    t2 = time.perf_counter()
    t3 = time.perf_counter()
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "start": t2 - t1, "close": t4 - t3}))
"""


def cluster_floor() -> dict:
    """Seconds a fresh process takes to import Dask, start a 2-worker LocalCluster, close it.

    The least a command with ``--scheduler local:2`` spends beyond its work (the work
    runs here while the cluster starts, but not while Dask is imported or the cluster
    closes).
    """
    out = subprocess.run(
        [sys.executable, "-c", _FLOOR], capture_output=True, text=True, check=False
    )
    if out.returncode != 0:
        raise RuntimeError(f"cluster start failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def random_controllable_layout(n: int, seed: int = 0) -> ta.ThrusterConfig:
    """Thrusters on a 1 m box with random unit directions, the first seed that positively spans."""
    for s in range(seed, seed + 1000):
        rng = np.random.default_rng([n, s])
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        pos = rng.uniform(-1, 1, size=(n, 3))
        cfg = ta.ThrusterConfig(
            names=tuple(f"R{i}" for i in range(n)), positions=pos, directions=dirs, f_max=1.0
        )
        if n > 40 or ta.positive_span(cfg):
            return cfg
    raise RuntimeError(f"no positively spanning random layout of {n} thrusters")


def layout_file(n: int, folder: Path, seed: int = 0) -> Path:
    """Write the random layout of ``n`` thrusters to ``folder`` and return its path."""
    path = folder / f"random{n}.toml"
    ta.save_config(random_controllable_layout(n, seed), path)
    return path


def measure(argv: list[str]) -> dict:
    """Run ``thrustalloc ARGV`` in a fresh process: exit code, seconds, peak MB, CPU seconds.

    The CPU time adds the process's own and that of its children (the worker
    processes of a local Dask cluster, and the forkserver they are forked from, which
    is stopped first so that it and they are counted), imports included.
    """
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(argv)],
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"thrustalloc {' '.join(argv)} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def scratch() -> tempfile.TemporaryDirectory:
    """A temporary folder for layouts and outputs."""
    return tempfile.TemporaryDirectory(prefix="thrustalloc-bench-")


_SPIN = r"""
import sys, time
t0 = time.perf_counter(); c0 = time.process_time()
while time.perf_counter() - t0 < float(sys.argv[1]):
    pass
print(time.process_time() - c0)
"""


def cores_available(seconds: float = 1.5) -> tuple[float, float]:
    """Cores this session gets with 1 and with 2 busy processes (CPU s per wall s).

    On a machine shared with other sessions the kernel shares the CPU between sessions
    (autogroups), not between processes: two processes of one session may get no more
    than one does. The ratio of the two numbers bounds any speed-up from 2 workers.
    """
    found = []
    for count in (1, 2):
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", _SPIN, str(seconds)], stdout=subprocess.PIPE, text=True
            )
            for _ in range(count)
        ]
        found.append(sum(float(p.communicate()[0]) for p in procs) / seconds)
    return found[0], found[1]

"""Local Dask workers start warm, single-threaded, without the profiler or the trim threshold."""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("distributed", reason="the dask extra is not installed")

from thrustalloc.forks import can_fork
from thrustalloc.local_cluster import CHORES, FORK_VARIABLE

# Run in a fresh interpreter, so that the workers are forked from the forkserver it starts
# or, asked for, from it (Linux).
SCRIPT = r"""
import json, os, sys
from distributed import Client
from thrustalloc.local_cluster import CHORES, fork_workers, start_local_cluster

if fork_workers():  # what is loaded here comes with the fork: a kernel, loaded once here
    import numpy as np
    from thrustalloc.files import load_config
    from thrustalloc.spanning import subset_positive_span
    subset_positive_span(load_config("paper16"), np.arange(8)[None, :])

def blas_threads():
    from thrustalloc.forks import blas_threads
    return list(blas_threads().values())

def state():
    import dask, psutil
    kernel = sys.modules.get("thrustalloc._span_kernel")
    return {
        "modules": sorted(m for m in ("numba", "thrustalloc.warm", "thrustalloc.sim._kernel",
                                      "thrustalloc._span_kernel") if m in sys.modules),
        "loaded": bool(kernel and kernel.positively_spanning.signatures),
        "omp": os.environ.get("OMP_NUM_THREADS"),
        "openblas": os.environ.get("OPENBLAS_NUM_THREADS"),
        "blas": blas_threads(),
        "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
        "profile": dask.config.get("distributed.worker.profile.enabled"),
        "gil": dask.config.get("distributed.admin.system-monitor.gil.enabled"),
        "chores": {k: dask.config.get(k) for k in CHORES},
        "parent": psutil.Process().ppid(),
    }

cluster = start_local_cluster(2)
with Client(cluster) as client:
    threads = [w["nthreads"] for w in client.scheduler_info()["workers"].values()]
    states = list(client.run(state).values())
cluster.close()
print(json.dumps({"threads": threads, "states": states, "me": os.getpid(),
                  "fork": fork_workers(), "here": blas_threads()}))
"""


@pytest.mark.parametrize("fork", ["", "1"], ids=["forkserver", "forked-here"])
def test_workers_start_warm_and_single_threaded(fork):
    env = {**os.environ, FORK_VARIABLE: fork}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
        env=env,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["fork"] == (fork == "1" and can_fork())
    assert got["threads"] == [1, 1]
    assert len(got["states"]) == 2
    for state in got["states"]:
        assert state["omp"] == state["openblas"] == "1"
        assert state["blas"] and set(state["blas"]) == {1}  # the library's own count
        assert state["trim"] is None and state["profile"] is False and state["gil"] is False
        assert state["chores"] == CHORES
        if got["fork"]:  # forked from the script, with the kernel it had loaded
            assert state["parent"] == got["me"]
            assert "numba" in state["modules"] and state["loaded"]
            assert "thrustalloc.warm" not in state["modules"]  # nothing loaded for nothing
        else:  # forked by the forkserver: numba and both kernels came with the fork
            assert state["parent"] != got["me"]
            assert state["modules"] == [
                "numba", "thrustalloc._span_kernel", "thrustalloc.sim._kernel",
                "thrustalloc.warm",
            ]  # fmt: skip


def test_warm_loads_every_kernel_in_a_fresh_process():
    code = (
        "import sys, thrustalloc.warm as w; "
        "print(w.warm(), sorted(m for m in ('numba', 'thrustalloc.sim._kernel', "
        "'thrustalloc._span_kernel') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == (
        "0.0 ['numba', 'thrustalloc._span_kernel', 'thrustalloc.sim._kernel']"
    )


def slow_chunk(x):
    import os
    import time

    time.sleep(0.5)
    return x, os.getpid()


def failing_chunk(x):
    raise ValueError(f"chunk {x} failed")


def test_chunks_run_here_while_the_cluster_starts_and_keep_their_order():
    import os

    import psutil

    from thrustalloc.parallel import ChunkRunner, map_chunks

    before = {p.pid for p in psutil.Process().children(recursive=True)}
    out = map_chunks(slow_chunk, range(20), scheduler="local:2")
    assert [x for x, _ in out] == list(range(20))
    where = [pid == os.getpid() for _, pid in out]
    assert where[0]  # the first chunk starts here at once, before any worker is up
    assert not all(where)  # and the workers took the later ones
    assert where == sorted(where, reverse=True)  # here first, then on the workers
    # a map that is over before the workers are up ran here; the cluster is still closed
    with ChunkRunner("local:2") as runner:
        assert runner.map(lambda x: x + 1, range(3)) == [1, 2, 3]
    assert runner._cluster is None
    # no worker is left (the forkserver stays, as multiprocessing's servers do, till exit)
    left = [
        p
        for p in psutil.Process().children(recursive=True)
        if p.pid not in before
        and not any(k in " ".join(p.cmdline()) for k in ("forkserver", "resource_tracker"))
    ]
    _, alive = psutil.wait_procs(left, timeout=10)
    assert alive == []


def test_an_error_in_a_chunk_run_here_is_raised_as_on_the_cluster():
    from thrustalloc.parallel import map_chunks

    with pytest.raises(ValueError, match="chunk 0 failed"):
        map_chunks(failing_chunk, range(4), scheduler="local:2")


def test_the_forkserver_preload_imports_no_optional_package_of_dask_here():
    """Dask's own forkserver preload imports pandas and its other optional packages into
    this process (2-15 s, beside a chunk that holds the GIL); ours replaces it."""
    script = (
        "import sys\n"
        "from thrustalloc.local_cluster import _forkserver_preload\n"
        "_forkserver_preload()\n"
        "print(sorted(m for m in ('pandas', 'lz4', 'pyarrow', 'bokeh') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr

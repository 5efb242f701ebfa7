"""Local Dask workers start warm, single-threaded, without the profiler or the trim threshold."""

import json
import multiprocessing
import subprocess
import sys

import pytest

pytest.importorskip("distributed", reason="the dask extra is not installed")

# Run in a fresh interpreter, so that its forkserver is the one the cluster starts.
SCRIPT = r"""
import json, os, sys
from distributed import Client
from thrustalloc.local_cluster import start_local_cluster

def state():
    import dask, psutil
    return {
        "modules": sorted(m for m in ("numba", "thrustalloc.warm", "thrustalloc.sim._kernel",
                                      "thrustalloc._span_kernel") if m in sys.modules),
        "omp": os.environ.get("OMP_NUM_THREADS"),
        "openblas": os.environ.get("OPENBLAS_NUM_THREADS"),
        "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
        "profile": dask.config.get("distributed.worker.profile.enabled"),
        "parent": psutil.Process().ppid(),
    }

cluster = start_local_cluster(2)
with Client(cluster) as client:
    threads = [w["nthreads"] for w in client.scheduler_info()["workers"].values()]
    states = list(client.run(state).values())
cluster.close()
print(json.dumps({"threads": threads, "states": states, "me": os.getpid()}))
"""


@pytest.mark.skipif(
    "forkserver" not in multiprocessing.get_all_start_methods(), reason="no forkserver here"
)
def test_workers_are_forked_warm_and_single_threaded():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=300
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["threads"] == [1, 1]
    assert len(got["states"]) == 2
    for state in got["states"]:
        # before any chunk ran: numba and both kernels came with the fork
        assert state["modules"] == [
            "numba", "thrustalloc._span_kernel", "thrustalloc.sim._kernel", "thrustalloc.warm",
        ]  # fmt: skip
        assert state["omp"] == state["openblas"] == "1"
        assert state["trim"] is None and state["profile"] is False
        assert state["parent"] != got["me"]  # forked by the forkserver, not spawned here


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

"""A fork under ``safe_forks`` waits until no other thread loads a kernel or imports a module.

Without the wait, the child would inherit the lock that thread held, and hang for ever
on its first kernel or on that module: each case runs in a fresh interpreter, forks
while another thread holds the lock, and has the child take it again within a deadline.
"""

import subprocess
import sys
import textwrap

import pytest

from thrustalloc.forks import can_fork

pytestmark = pytest.mark.skipif(not can_fork(), reason="workers are not forked here")

# The child tries what it inherited; SIGALRM ends it with 3 when a lock is held for ever.
CHILD = """
def in_child(attempt):
    import os, signal
    signal.signal(signal.SIGALRM, lambda *a: os._exit(3))
    signal.alarm(5)
    attempt()
    os._exit(0)

def fork_and_wait(attempt):
    import os, time
    t0 = time.monotonic()
    with safe_forks():
        pid = os.fork()
    if pid == 0:
        in_child(attempt)
    waited = time.monotonic() - t0
    _, status = os.waitpid(pid, 0)
    print(waited, os.waitstatus_to_exitcode(status))
"""


def run(script: str, guarded: bool = True) -> tuple[float, int]:
    head = "from thrustalloc.forks import safe_forks\n"
    if not guarded:
        head = "import contextlib\nsafe_forks = contextlib.nullcontext\n"
    out = subprocess.run(
        [sys.executable, "-c", head + CHILD + textwrap.dedent(script)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    waited, code = out.stdout.split()
    return float(waited), int(code)


HOLD_COMPILER = """
import threading, time
from numba.core.compiler_lock import global_compiler_lock
held = threading.Event()

def load_kernel():  # as numba does while it loads a kernel from its cache
    with global_compiler_lock:
        held.set()
        time.sleep(0.5)

threading.Thread(target=load_kernel).start()
held.wait()
fork_and_wait(lambda: global_compiler_lock.acquire())
"""


def test_a_fork_waits_for_a_kernel_being_loaded():
    waited, code = run(HOLD_COMPILER)
    assert code == 0  # the child can load kernels of its own
    assert waited > 0.3  # the fork waited for the other thread to finish


def test_without_the_guard_the_child_would_hang_on_numba():
    waited, code = run(HOLD_COMPILER, guarded=False)
    assert code == 3 and waited < 0.3  # the case above is a real one


SLOW_IMPORT = """
import pathlib, sys, tempfile, threading, time
folder = tempfile.mkdtemp()
pathlib.Path(folder, "slow_module.py").write_text(
    "import time\\ntime.sleep(0.5)\\nDONE = True\\n"
)
sys.path.insert(0, folder)
threading.Thread(target=lambda: __import__("slow_module")).start()
time.sleep(0.1)  # the import is under way

def attempt():
    import slow_module
    assert slow_module.DONE

fork_and_wait(attempt)
"""


def test_a_fork_waits_for_a_module_being_imported():
    waited, code = run(SLOW_IMPORT)
    assert code == 0  # the child has the whole module
    assert waited > 0.2


def test_without_the_guard_the_child_would_hang_on_the_import():
    _, code = run(SLOW_IMPORT, guarded=False)
    assert code != 0


def test_a_forked_worker_gets_one_blas_thread():
    script = """
    import os
    import numpy
    from thrustalloc.forks import blas_threads, set_blas_threads

    def attempt():
        got = blas_threads()
        if not got or set(got.values()) != {1}:
            os._exit(4)

    set_blas_threads(2)  # two here, whatever this machine has
    assert blas_threads() and set(blas_threads().values()) == {2}
    fork_and_wait(attempt)
    assert set(blas_threads().values()) == {2}  # given back after the fork
    """
    _, code = run(script)
    assert code == 0


BLAS_BESIDE = """
import os, threading, time
import numpy as np
from thrustalloc.forks import set_blas_threads

set_blas_threads(2)
if ONE_THREAD:  # as a cluster starting in the background does, before any chunk runs
    set_blas_threads(1)
a, b = np.ones((2000, 6)), np.ones((6, 2000))
done = threading.Event()

def chunk():  # large products: OpenBLAS would use its threads
    for _ in range(300):
        a @ b
    done.set()

threading.Thread(target=chunk, daemon=True).start()
for _ in range(20):
    with safe_forks():
        pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
print(0.0, 0 if done.wait(60) else 5)
"""


def test_a_fork_beside_a_blas_call_leaves_that_call_to_finish():
    _, code = run("ONE_THREAD = True\n" + BLAS_BESIDE)
    assert code == 0


LOGGING_BESIDE = """
import logging, os, sys, threading
log = logging.getLogger("beside")
handler = logging.StreamHandler(sys.stderr)
log.addHandler(handler)
log.setLevel(logging.INFO)
stop = threading.Event()

def chatter():  # as Dask's event loop logs while a worker is forked
    while not stop.is_set():
        log.info("x" * 2000)

threading.Thread(target=chatter, daemon=True).start()
codes = []
for _ in range(30):
    with safe_forks():
        pid = os.fork()
    if pid == 0:
        in_child(lambda: log.info("child"))
    _, status = os.waitpid(pid, 0)
    codes.append(os.waitstatus_to_exitcode(status))
stop.set()
print(0.0, max(codes))
"""


def test_a_fork_beside_a_logging_thread_leaves_the_child_its_log():
    _, code = run(LOGGING_BESIDE)
    assert code == 0

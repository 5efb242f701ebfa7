"""Importing this module loads thrustalloc's compiled kernels into the process.

The forkserver of a local Dask cluster imports it before forking any worker
(``thrustalloc.local_cluster``), so that every worker starts with numba imported and
the kernels in memory instead of loading them itself: the rigid-body integrator and
the LP simplex (by flying 0.1 s of the built-in manoeuvre with ``lp``) and the
positive-span test of subset sweeps. Each comes from numba's on-disk cache, or is
compiled once when the cache has none. :func:`warm` does the same when called; it is
safe to call again (the second call costs nothing).

Nothing imports this module but that forkserver (``import thrustalloc`` does not).
A kernel that cannot be loaded (numba missing, a broken cache) is left alone here: a
worker then loads or compiles it on first use, and reports any error there.
"""

from __future__ import annotations

import contextlib
import time

__all__ = ["warm"]

_DONE: dict[str, float] = {}


def warm() -> float:
    """Load the compiled kernels; return the seconds it took (0.0 when already done).

    Returns
    -------
    float
        Seconds spent loading or compiling.

    Examples
    --------
    >>> from thrustalloc.warm import warm
    >>> warm() >= 0.0
    True
    >>> warm()
    0.0
    """
    if "seconds" in _DONE:
        return 0.0
    t0 = time.perf_counter()
    # an optimisation only: a kernel that fails here is loaded (or fails) on first use
    with contextlib.suppress(Exception):
        import numpy as np

        from thrustalloc.allocators import allocator
        from thrustalloc.files import load_config
        from thrustalloc.sim import default_scenario
        from thrustalloc.sim.closed_loop import run
        from thrustalloc.spanning import subset_positive_span

        scenario = default_scenario(duration=0.1)
        run(scenario, allocator("lp", scenario.layout))
        subset_positive_span(load_config("paper16"), np.arange(8)[None, :])
    _DONE["seconds"] = time.perf_counter() - t0
    return _DONE["seconds"]


warm()

"""The thrust limits' rule, compiled (numba): one pass over the thrusters.

:func:`obeyed` is the test behind :func:`thrustalloc.allocators.limits.parse_limits`
(every limit a caller sets goes through it); the message of a limit that fails it comes
from that module. Imported when limits are first set, never by ``import thrustalloc``.
"""

from __future__ import annotations

from thrustalloc.solvers.jitcache import njit

__all__ = ["obeyed"]


@njit(cache=True, nogil=True)
def obeyed(lo, hi, rated):  # pragma: no cover - compiled
    """True when ``0 <= lo_j <= hi_j <= rated_j`` for every ``j`` (a NaN or inf fails)."""
    ok = 0
    for j in range(lo.shape[0]):  # a comparison with a NaN is False
        ok += lo[j] >= 0.0 and lo[j] <= hi[j] and hi[j] <= rated[j]
    return ok == lo.shape[0]

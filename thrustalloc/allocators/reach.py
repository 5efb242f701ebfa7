"""The independent feasibility check of a solver allocator: is a demand within reach.

When a backend's answer misses a demand and no cheap certificate shows the demand out
of reach, the ``Verdict`` asks this check. It
solves a small feasibility LP (least fuel with ``M u = b`` inside the bounds, in the
allocator's scaled units) on HiGHS first, whose Farkas ray is checked here (so its word
is not needed), then on one backend of another family, whose status is trusted only
for answers from a family other than its own. The allocator prepares the LPs once
(:func:`reach_lps`), keeps their bounds in step with the limits in force and calls
:func:`reach_solve` at most once per demand.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocators.verdict import Verdict
from thrustalloc.errors import ThrustAllocError
from thrustalloc.solvers import LP, Prepared, SolverStatus, available_backends, get_backend

__all__ = ["family", "reach_lps", "reach_solve"]

FloatArray = NDArray[np.float64]

#: ``(in_reach, thrusts or None, (family or None, note))``: ``family`` is None for a
#: verified certificate (Farkas ray or thrusts that meet the demand), else the family
#: whose status is the only evidence.
Found = tuple[bool, "FloatArray | None", tuple["str | None", str]]


def family(backend: str) -> str:
    """The solver implementation behind a backend name (``scipy`` is HiGHS).

    Examples
    --------
    >>> family("cvxpy:HIGHS"), family("qpsolvers:daqp"), family("cvxpy:SCIPY")
    ('highs', 'daqp', 'highs')
    """
    name = backend.split(":", 1)[-1].lower()
    return "highs" if name in ("highs", "scipy") else name


def reach_lps(backends: Sequence[str], problem: LP) -> list[tuple[str, Prepared]]:
    """``problem`` prepared on the first two installed ``backends`` of distinct families.

    Examples
    --------
    >>> from thrustalloc.solvers import LP
    >>> lp = LP([1.0, 1.0], A_eq=[[1.0, -1.0]], b_eq=[0.0], lb=[0, 0], ub=[1, 1])
    >>> [name for name, _ in reach_lps(("highs", "cvxpy:HIGHS", "clarabel"), lp)]
    ['highs', 'clarabel']
    """
    installed = set(available_backends("lp"))
    lps: list[tuple[str, Prepared]] = []
    for name in backends:
        if name not in installed or len(lps) == 2:
            continue
        if lps and family(name) == family(lps[0][0]):
            continue
        settings = {"lp_bound_margin": 0.0} if name == "daqp" else {}
        lps.append((name, get_backend(name).prepare(problem, **settings)))
    return lps


def reach_solve(
    lps: Sequence[tuple[str, Prepared]],
    wrench: FloatArray,
    row_scale: FloatArray,
    f_scale: FloatArray,
    verdict: Verdict,
) -> tuple[Found | None, tuple[str, FloatArray] | None]:
    """Tell whether ``wrench`` is within reach, by the feasibility LPs in turn.

    Parameters
    ----------
    lps : sequence of (str, Prepared)
        From :func:`reach_lps`, with the bounds in force.
    wrench : ndarray, shape (6,)
        The demand, N·m and N.
    row_scale, f_scale : ndarray
        The allocator's units: ``b = row_scale * wrench``, thrusts ``f_scale * u``.
    verdict : Verdict
        The allocator's, which checks a Farkas ray and thrusts found.

    Returns
    -------
    found : tuple or None
        See :data:`Found`; None when no LP settles it.
    answer : (str, ndarray) or None
        The backend and thrusts that meet the demand, when one found them.

    Examples
    --------
    >>> import numpy as np
    >>> import thrustalloc as ta
    >>> from thrustalloc.allocators.verdict import Verdict
    >>> from thrustalloc.solvers import LP
    >>> cfg = ta.load_config("paper16")
    >>> lp = LP(np.ones(16), A_eq=cfg.D, b_eq=np.zeros(6), lb=cfg.f_min, ub=cfg.f_max)
    >>> lps = reach_lps(["highs"], lp)
    >>> far = np.array([0, 0, 0, 1.0, 0, 0])  # 1 N: beyond what the x thrusters make
    >>> verdict = Verdict(cfg, cfg.f_min, cfg.f_max)
    >>> found, answer = reach_solve(lps, far, np.ones(6), np.ones(16), verdict)
    >>> found[0], found[2][1], answer
    (False, 'Farkas certificate from highs, checked', None)
    """
    b = row_scale * wrench
    trusted: Found | None = None
    for name, prepared in lps:
        try:
            sol = prepared.solve(b_eq=b)
        except ThrustAllocError:
            prepared.reset()
            continue
        if sol.status is SolverStatus.INFEASIBLE:
            ray = prepared.farkas()
            if ray is not None:
                y = row_scale * ray[:6]
                if verdict.separates(y, wrench) or verdict.separates(-y, wrench):
                    return (False, None, (None, f"Farkas certificate from {name}, checked")), None
            if trusted is None:
                trusted = (False, None, (family(name), f"infeasible on {name}"))
            continue
        if sol.status is not SolverStatus.OPTIMAL:
            prepared.reset()
            continue
        thrusts = sol.x * f_scale
        if verdict.met(thrusts, wrench):
            return (True, thrusts, (None, f"{name} finds thrusts that meet it")), (name, thrusts)
    return trusted, None

"""The KKT polish as the backends use it: which problems get it, and what they return.

A backend that solves QPs only approximately (interior point, ADMM, HiGHS' QP solver)
pops its ``kkt_polish`` setting with :func:`polish_setting` when preparing, and passes
each answer through :func:`polished`: the answer comes back certified (status
``OPTIMAL``, ``Solution.error_bound`` set) or as the backend gave it, labelled
approximate in ``raw_status``. See :mod:`thrustalloc.solvers.polish`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .polish import KktPolish
from .problems import QP, FloatArray, SolverStatus

if TYPE_CHECKING:
    from .prepared import Prepared

__all__ = ["polish_for", "polish_setting", "polished"]


def polish_for(problem: QP) -> KktPolish | None:
    """The polish of a QP without inequality rows, or None (nothing it can certify).

    Parameters
    ----------
    problem : QP
        The problem a backend prepares.

    Returns
    -------
    KktPolish or None
        None when the QP has inequality rows or ``P`` is singular on the rows' null
        space.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.solvers import QP
    >>> polish_for(QP(np.eye(2), [0.0, 0.0], A_ub=[[1.0, 1.0]], b_ub=[1.0])) is None
    True
    """
    if problem.A_ub is not None:
        return None
    polish = KktPolish(problem.P, problem.A_eq)
    return polish if polish.mu > 0 else None


def polish_setting(settings: dict[str, Any], problem: Any) -> KktPolish | None:
    """Pop the backends' ``kkt_polish`` setting (default True); the polish it asks for.

    Parameters
    ----------
    settings : dict
        A backend's settings; ``kkt_polish`` is removed from it (the solver never sees it).
    problem : LP or QP
        The problem being prepared.

    Returns
    -------
    KktPolish or None
        :func:`polish_for` the problem when it is a QP and the setting is true.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.solvers import QP
    >>> opts = {"kkt_polish": False, "verbose": False}
    >>> polish_setting(opts, QP(np.eye(2), [0.0, 0.0])), opts
    (None, {'verbose': False})
    """
    wanted = bool(settings.pop("kkt_polish", True))
    return polish_for(problem) if wanted and isinstance(problem, QP) else None


def polished(
    prepared: Prepared,
    polish: KktPolish | None,
    x: FloatArray | None,
    status: SolverStatus,
    raw: str,
) -> tuple[FloatArray | None, SolverStatus, str]:
    """A backend's answer after its polish: certified, or kept and labelled approximate.

    Sets ``prepared.error_bound`` (NaN unless certified).

    Parameters
    ----------
    prepared : Prepared
        The prepared problem just solved (its current vectors are the problem's).
    polish : KktPolish or None
        Its polish (None: the answer is returned as it is).
    x : ndarray or None
        The backend's answer.
    status : SolverStatus
        The backend's status.
    raw : str
        The backend's own status.

    Returns
    -------
    x, status, raw
        The certified answer with status ``OPTIMAL`` and the bound in ``raw``; else the
        backend's own, with ``raw`` saying the certificate failed.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.solvers import QP, get_backend
    >>> prepared = get_backend("osqp").prepare(QP(np.eye(2), [-2.0, 0.5], lb=[0, 0], ub=[1, 1]))
    >>> sol = prepared.solve()
    >>> sol.x.tolist(), bool(sol.error_bound < 1e-12)
    ([1.0, 0.0], True)
    """
    prepared.error_bound = np.nan
    if polish is None or x is None:
        return x, status, raw
    z, bound = polish.polish(x, prepared.cost, prepared.lb, prepared.ub, prepared.b_eq)
    if z is None:
        return x, status, f"{raw}; approximate: KKT certificate failed"
    prepared.error_bound = bound
    return z, SolverStatus.OPTIMAL, f"{raw}; polished: |x - x*| <= {bound:.1e}"

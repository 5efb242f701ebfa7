"""Neutral solver layer: LP/QP problems and the backends that solve them.

Nothing here knows about thrusters.  ``import thrustalloc.solvers`` imports no solver
package: every backend declares the modules it needs (:attr:`Backend.requires`),
availability is probed with :func:`importlib.util.find_spec`, and the solver package
itself is imported when a problem is prepared.

Backend order
-------------
:func:`all_backends` and :func:`available_backends` list backends in this fixed order,
fastest exact ones first:

0. ``simplex`` (compiled warm-started dual simplex, LP only; exact, HiGHS as fallback),
   ``explicit`` (precomputed optimal bases, LP only; exact, HiGHS as fallback),
1. ``daqp`` (dual active set, LP and QP),
2. ``highs`` (highspy: dual simplex for LPs, active-set QP),
3. ``clarabel`` (interior point, LP and QP),
4. ``osqp`` (ADMM, LP and QP, approximate),
5. ``qpsolvers:<solver>`` for ``quadprog, daqp, clarabel, highs, osqp, proxqp, piqp,
   cvxopt, ecos, scs`` (QP only),
6. ``cvxpy:<SOLVER>`` for ``CLARABEL, HIGHS, DAQP, OSQP, SCIPY, ECOS, SCS``.

Examples
--------
>>> from thrustalloc.solvers import LP, get_backend
>>> prepared = get_backend("daqp").prepare(LP([1.0, 2.0], A_eq=[[1.0, 1.0]], b_eq=[1.0],
...                                           lb=[0.0, 0.0], ub=[1.0, 1.0]))
>>> prepared.solve(b_eq=[0.5]).x
array([0.5, 0. ])
"""

from __future__ import annotations

from typing import Any

from thrustalloc.errors import BackendNotFound

from . import clarabel_, cvxpy_, daqp_, dualsimplex_, explicit_, highs_, osqp_, qpsolvers_
from .base import Backend, Prepared
from .problems import LP, QP, Solution, SolverStatus

__all__ = [
    "LP",
    "QP",
    "Backend",
    "Prepared",
    "Solution",
    "SolverStatus",
    "all_backends",
    "available_backends",
    "elastic_chain",
    "get_backend",
    "solve",
]

_REGISTRY: dict[str, Backend] = {}
_AVAILABLE: list[Backend] | None = None


def _registry() -> dict[str, Backend]:
    if not _REGISTRY:
        for b in (
            dualsimplex_.SimplexBackend(),
            explicit_.ExplicitBackend(),
            daqp_.DaqpBackend(),
            highs_.HighsBackend(),
            clarabel_.ClarabelBackend(),
            osqp_.OsqpBackend(),
            *qpsolvers_.backends(),
            *cvxpy_.backends(),
        ):
            _REGISTRY[b.name] = b
    return _REGISTRY


def all_backends() -> list[Backend]:
    """Return every known backend, installed or not, in the documented order.

    Returns
    -------
    list of Backend
        See the module docstring for the order.
    """
    return list(_registry().values())


def available_backends(kind: str | None = None, *, exact: bool | None = None) -> list[str]:
    """Return the names of the installed backends, in the documented order.

    Probing uses ``find_spec`` only (no solver is imported) and is done once, then
    cached for the life of the process.

    Parameters
    ----------
    kind : {"lp", "qp"}, optional
        Keep only backends solving this problem kind.
    exact : bool, optional
        With ``kind``: keep only the backends exact (True) or approximate (False) for
        that kind (see :attr:`Backend.approximate`; ``thrustalloc backends`` prints
        the labels).

    Returns
    -------
    list of str
        Backend names, for :func:`get_backend`.
    """
    global _AVAILABLE
    if kind is not None and kind not in ("lp", "qp"):
        raise ValueError(f"kind must be 'lp', 'qp' or None, not {kind!r}")
    if exact is not None and kind is None:
        raise ValueError("exact= needs a kind ('lp' or 'qp')")
    if _AVAILABLE is None:
        _AVAILABLE = [b for b in _registry().values() if b.available()]
    return [
        b.name
        for b in _AVAILABLE
        if (kind is None or kind in b.kinds) and (exact is None or exact != b.is_approximate(kind))  # type: ignore[arg-type]
    ]


def get_backend(name: str) -> Backend:
    """Return the backend called ``name``.

    Parameters
    ----------
    name : str
        A name from :func:`all_backends` (``"daqp"``, ``"cvxpy:CLARABEL"``, ...).

    Returns
    -------
    Backend
        The backend, known to be installed.

    Raises
    ------
    BackendNotFound
        Unknown name (the message lists the valid ones), or a known backend that is
        not installed (the message gives the pip command that installs it).
    """
    reg = _registry()
    backend = reg.get(name)
    if backend is None and name.startswith("cvxpy:") and name[6:] and name[6:] == name[6:].upper():
        backend = cvxpy_.installed_solver(name[6:])
    if backend is None:
        raise BackendNotFound(f"unknown solver backend {name!r}; known backends: {', '.join(reg)}")
    if not backend.available():
        raise BackendNotFound(
            f"solver backend {name!r} is not installed; install it with: {backend.install}"
        )
    return backend


def elastic_chain(
    exact: Prepared,
    nearest: Prepared,
    at_error: Prepared,
    rs: Any,
    cs: Any,
    rtol: float,
    atol: float,
) -> dualsimplex_.ElasticChain | None:
    """One compiled call for an LP and its elastic forms, when their backend has one.

    See :class:`~thrustalloc.solvers.dualsimplex_.ElasticChain` for the problems and
    the arguments.

    Returns
    -------
    ElasticChain or None
        None unless all three problems are prepared on the ``simplex`` kernel with the
        elastic shapes.
    """
    try:
        return dualsimplex_.ElasticChain(exact, nearest, at_error, rs, cs, rtol, atol)
    except ValueError:
        return None


def solve(problem: LP | QP, backend: str, **settings: Any) -> Solution:
    """Prepare and solve a problem once.

    Parameters
    ----------
    problem : LP or QP
        The problem.
    backend : str
        Backend name.
    **settings
        Backend settings overriding its defaults.

    Returns
    -------
    Solution
        The solution.
    """
    return get_backend(backend).prepare(problem, **settings).solve()

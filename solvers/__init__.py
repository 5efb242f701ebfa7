"""Neutral solver layer: LP/QP problems and the backends that solve them.

Nothing here knows about thrusters.  ``import thrustalloc.solvers`` imports no solver
package: every backend declares the modules it needs (:attr:`Backend.requires`),
availability is probed with :func:`importlib.util.find_spec`, and the solver package
itself is imported when a problem is prepared.

Backend order
-------------
Each backend module registers its backends when imported
(``register``); this package imports them in this
order, so :func:`all_backends` and :func:`available_backends` list backends in this
fixed order, fastest exact ones first:

0. ``simplex`` (compiled warm-started dual simplex, LP only; exact, HiGHS as fallback),
1. ``daqp`` (dual active set, LP and QP),
2. ``highs`` (highspy: dual simplex for LPs, active-set QP),
3. ``clarabel`` (interior point, LP and QP),
4. ``osqp`` (ADMM, LP and QP; approximate for LPs),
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

# isort: skip_file
from __future__ import annotations

# the backend modules, in the documented order: each registers its backends on import
from . import dualsimplex_, daqp_, highs_, clarabel_, osqp_, qpsolvers_, cvxpy_  # noqa: F401
from .base import Backend, Prepared
from .problems import LP, QP, Solution, SolverStatus
from .registry import all_backends, available_backends, get_backend
from .registry import solve as solve  # deprecated, not in __all__: goes in the next release

__all__ = [
    "LP",
    "QP",
    "Backend",
    "Prepared",
    "Solution",
    "SolverStatus",
    "all_backends",
    "available_backends",
    "get_backend",
]

r"""Compiled bounded-variable dual simplex, warm-started from the previous optimal basis.

For ``min c'x  s.t.  A_eq x = b_eq,  A_ub x <= b_ub,  lb <= x <= ub`` (inequality
rows get slack columns in ``[0, +inf)``) whether a basis is *dual feasible* does not
depend on the right-hand sides or on the bound values: with each nonbasic variable at
the bound the sign of its reduced cost asks for, the previous solve's optimal basis
is a dual feasible start for the next one. A solve is then a few dual simplex pivots,
each ``O(m N)``, with an explicit ``m x m`` basis inverse; problems re-solved every
control cycle with a new ``b`` cost microseconds whatever the number of columns.
The method is in :mod:`thrustalloc.solvers._simplex_kernel`, compiled by numba on
first use and cached on disk (numba is imported when a problem is prepared, never by
``import thrustalloc``).

Answers are exact: the final basis is refactorised and checked primal and dual
feasible from scratch, so the objective is a vertex's, to round-off. A solve that
hits the iteration cap or ends on a verdict that depends on an artificial bound (see
the kernel) is retried from the crash basis, then handed to the ``fallback`` backend
(HiGHS by default, prepared on first need), which also takes problems the kernel does
not fit (a free variable, no rows, rank-deficient rows).

``ElasticChain`` (:mod:`thrustalloc.solvers.elastic`,
re-exported here) runs, in one compiled call, an LP with equality rows and, when it is
infeasible, its elastic forms: least weighted L1 row error, then least cost at that
error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .base import Backend, Prepared
from .elastic import ElasticChain, elastic_chain
from .jitcache import compile_notice
from .problems import LP, QP, FloatArray, SolverStatus, stack_rows
from .registry import get_backend, register

__all__ = [
    "ElasticChain",  # from .elastic
    "SimplexBackend",
    "elastic_chain",  # from .elastic
    "independent_columns",
]

_KERNEL = str(Path(__file__).with_name("_simplex_kernel.py"))  # the compiled source

_RAW = {0: "optimal", 1: "infeasible", 2: "iteration limit", 3: "singular basis", 4: "uncertain"}


def independent_columns(A: FloatArray, prefer: np.ndarray) -> NDArray[np.int64]:
    """Linearly independent columns of ``A``, taken greedily in ``prefer`` order.

    A column is taken when its part orthogonal to those taken (Gram-Schmidt, twice) is
    longer than ``1e-8 * max(1, |column|)``; the search stops at ``m`` columns (a crash
    basis of the simplex). Fewer than ``m`` means ``A`` has that rank along ``prefer``.

    Parameters
    ----------
    A : ndarray, shape (m, N)
        The constraint matrix.
    prefer : array_like of int
        Column indices in the order they are tried.

    Returns
    -------
    ndarray of int64
        The columns taken, in the order they were taken (at most ``m``).

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    >>> independent_columns(A, np.array([0, 1, 2])).tolist()  # column 1 repeats column 0
    [0, 2]
    """
    m = A.shape[0]
    Q = np.zeros((m, 0))
    chosen: list[int] = []
    for j in prefer:
        v = A[:, j] - Q @ (Q.T @ A[:, j])
        v = v - Q @ (Q.T @ v)
        nv = float(np.linalg.norm(v))
        if nv > 1e-8 * max(1.0, float(np.linalg.norm(A[:, j]))):
            Q = np.hstack([Q, (v / nv)[:, None]])
            chosen.append(int(j))
            if len(chosen) == m:
                break
    return np.array(chosen, dtype=np.int64)


def _crash_basis(A: FloatArray, prefer: np.ndarray) -> np.ndarray | None:
    """``m`` linearly independent columns of ``A``, taken greedily in ``prefer`` order."""
    basis = independent_columns(A, prefer)
    return basis if len(basis) == A.shape[0] else None


class _SimplexPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        super().__init__(backend, problem)
        settings = dict(settings)
        self._fallback_name = str(settings.pop("fallback"))
        self._max_iter = int(settings.pop("max_iter"))
        self._ptol = float(settings.pop("primal_tol"))
        self._dtol = float(settings.pop("dual_tol"))
        self._fallback_settings = settings  # the rest is for the fallback
        self._fallback: Prepared | None = None
        self.fallbacks = 0  # solves answered by the fallback backend
        self.kernel = self._build(problem)
        if not self.kernel:
            self._fallback_prepared()

    def _build(self, problem: LP | QP) -> bool:
        """Set up the compiled problem; False when the method does not apply."""
        if not isinstance(problem, LP):
            return False
        A0, m_eq, m_ub = stack_rows(problem)
        m, n = A0.shape
        if m == 0 or m > n + m_ub:
            return False
        if np.any(np.isneginf(problem.lb) & np.isposinf(problem.ub)):
            return False  # free variables are not handled by the kernel
        from . import _simplex_kernel as kernel  # imports numba

        N = n + m_ub
        A = np.zeros((m, N))
        A[:, :n] = A0
        A[m_eq:, n:] = np.eye(m_ub)
        # crash basis: slack columns first, then columns with an infinite bound
        infinite = ~np.isfinite(problem.lb) | ~np.isfinite(problem.ub)
        order = np.concatenate(
            [np.arange(n, N), np.flatnonzero(infinite), np.flatnonzero(~infinite)]
        ).astype(np.int64)
        cold = _crash_basis(A, order)
        if cold is None:
            return False
        at = kernel.layout(m, N)
        F = np.zeros(at["F"][1])
        iw = np.zeros(at["iw"][1], dtype=np.int64)

        def view(name: str) -> FloatArray:
            return F[slice(*at[name])]

        c, lb, ub, b = view("c"), view("lb"), view("ub"), view("b")
        c[:n] = problem.c
        lb[:n], lb[n:] = problem.lb, 0.0
        ub[:n], ub[n:] = problem.ub, np.inf
        if problem.b_eq is not None:
            b[:m_eq] = problem.b_eq
        if problem.b_ub is not None:
            b[m_eq:] = problem.b_ub
        view("A")[:] = A.ravel()
        F[0], F[1] = self._ptol, self._dtol
        iw[0], iw[1], iw[2] = m, N, self._max_iter
        iw[slice(*at["cold"])] = cold
        # the buffers of Prepared become views into the kernel's arrays
        self.cost, self.lb, self.ub = c[:n], lb[:n], ub[:n]
        self.b_eq = b[:m_eq] if problem.b_eq is not None else None
        self.b_ub = b[m_eq:] if problem.b_ub is not None else None
        self._x = view("x")[:n]
        self._F, self._I = F, iw
        self.m, self.N = m, N
        self._simplex = kernel.simplex
        with compile_notice("simplex", _KERNEL, "the LP simplex kernel", 20):
            self.run()  # compiles or loads the kernel now, not on the first hot-path solve
        self._I[3] = 0
        return True

    def _fallback_prepared(self) -> Prepared:
        if self._fallback is None:
            self._fallback = get_backend(self._fallback_name).prepare(
                self.problem, **self._fallback_settings
            )
        return self._fallback

    def _delegate(self) -> tuple[FloatArray | None, SolverStatus, int, str]:
        self.fallbacks += 1
        fb = self._fallback_prepared()
        sol = fb.solve(c=self.cost, b_eq=self.b_eq, b_ub=self.b_ub, lb=self.lb, ub=self.ub)
        x = None if sol.status is not SolverStatus.OPTIMAL else sol.x
        return x, sol.status, sol.iterations, f"{sol.raw_status} ({fb.backend})"

    def reset(self) -> None:
        """Forget the warm-start basis: the next solve starts from the crash basis."""
        if self.kernel:
            self._I[3] = 0

    def run(self) -> int:
        """Solve the problem in the buffers with the kernel (cold retry); a status code."""
        st = self._simplex(self._F, self._I)
        if st > 1:  # iteration limit, singular or uncertain: once more from the crash basis
            self._I[3] = 0
            st = self._simplex(self._F, self._I)
        return int(st)

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        if not self.kernel:
            return self._delegate()
        if changed & 1:
            self._I[6] = 0  # the reduced costs depend on c
        st = self.run()
        iters = int(self._I[5])
        if st == 0:
            return self._x.copy(), SolverStatus.OPTIMAL, iters, "optimal"
        if st == 1:
            return None, SolverStatus.INFEASIBLE, iters, "infeasible"
        return self._delegate()

    @property
    def kernel_arrays(self) -> tuple[FloatArray, np.ndarray] | None:
        """The kernel's two state arrays ``(F, iw)`` (None when the kernel is not in use).

        For compiled code built on the kernel (the branch and bound of
        ``thrustalloc.solvers.branch``): the buffers ``lb``, ``ub``, ``b_eq`` are
        views into ``F``; the layout is :func:`~thrustalloc.solvers._simplex_kernel.layout`.
        """
        return (self._F, self._I) if self.kernel else None


class SimplexBackend(Backend):
    """Compiled bounded dual simplex, exact, warm-started (see the module docstring).

    Made for small dense LPs solved every control cycle with new right-hand sides or
    bounds (``m`` rows of a few, any number of columns). Settings: ``fallback``
    (backend for what the kernel cannot settle, default ``"highs"``), ``max_iter``
    (pivots per call, default 5,000), ``primal_tol`` (how far a basic value may lie
    outside its bounds, 1e-12, absolute), ``dual_tol`` (Harris' tolerance on reduced
    costs, 1e-9 relative to ``max |c|``; the final basis is polished to 1e-12); any
    other setting goes to the fallback.
    """

    name = "simplex"
    kinds = frozenset({"lp"})
    requires = ("numba", "highspy")  # the kernel, the default fallback
    approximate: frozenset[str] = frozenset()
    install = "pip install numba highspy"
    defaults: ClassVar[dict[str, Any]] = {
        "fallback": "highs",
        "max_iter": 5000,
        "primal_tol": 1e-12,
        "dual_tol": 1e-9,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _SimplexPrepared(self.name, problem, settings)


register(SimplexBackend())

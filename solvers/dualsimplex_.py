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

:class:`ElasticChain` runs, in one compiled call, an LP with equality rows and, when
it is infeasible, its elastic forms: least weighted L1 row error, then least cost at
that error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .base import Backend, Prepared
from .jitcache import compile_notice
from .problems import LP, QP, FloatArray, SolverStatus, stack_rows
from .registry import get_backend, register

__all__ = ["ElasticChain", "SimplexBackend", "elastic_chain"]

_KERNEL = str(Path(__file__).with_name("_simplex_kernel.py"))  # the compiled source

_RAW = {0: "optimal", 1: "infeasible", 2: "iteration limit", 3: "singular basis", 4: "uncertain"}


def _crash_basis(A: FloatArray, prefer: np.ndarray) -> np.ndarray | None:
    """``m`` linearly independent columns of ``A``, taken greedily in ``prefer`` order."""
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
                return np.array(chosen, dtype=np.int64)
    return None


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
        :mod:`thrustalloc.solvers.branch`): the buffers ``lb``, ``ub``, ``b_eq`` are
        views into ``F``; the layout is :func:`~thrustalloc.solvers._simplex_kernel.layout`.
        """
        return (self._F, self._I) if self.kernel else None


def _warm_demands(m: int) -> tuple[FloatArray, FloatArray]:
    """Zero right-hand sides, writable and read-only: numba compiles one version each."""
    ro = np.zeros(m)
    ro.setflags(write=False)
    return np.zeros(m), ro


class ElasticChain:
    r"""An LP with equality rows and, when it is infeasible, its elastic forms, in one call.

    Given three problems prepared on the ``simplex`` backend::

        exact:    min c'x      s.t.  A x = b,                       lb <= x <= ub
        nearest:  min 1's      s.t.  A x - s+ + s- = b,             lb <= x <= ub, s >= 0
        at_error: min c'x      s.t.  A x - s+ + s- = b,  1's <= e,  lb <= x <= ub, s >= 0

    (``s = [s+, s-]``, any column order as long as the first ``n`` are ``x``, and the
    elastic problems may weight the row errors) :meth:`solve` sets ``b = rs * w``,
    solves ``exact`` and, when it is infeasible, ``nearest`` and then ``at_error``
    with ``e = e* (1 + rtol) + atol``; each keeps its own warm-start basis. It returns
    ``cs * x`` for the first ``n`` variables.

    Parameters
    ----------
    exact, nearest, at_error : Prepared
        Prepared on the ``simplex`` backend, with the kernel in use (``.kernel``).
    rs : array_like, shape (m,)
        Row scales applied to ``w``.
    cs : array_like, shape (n,)
        Column scales applied to the answer.
    rtol, atol : float
        Slack on the minimal error.
    """

    def __init__(
        self,
        exact: Prepared,
        nearest: Prepared,
        at_error: Prepared,
        rs: FloatArray,
        cs: FloatArray,
        rtol: float,
        atol: float,
    ) -> None:
        parts = (exact, nearest, at_error)
        if not all(isinstance(p, _SimplexPrepared) and p.kernel for p in parts):
            raise ValueError("ElasticChain needs three problems prepared by the simplex kernel")
        e, ne, ae = parts  # type: ignore[assignment]
        if not (e.m == ne.m == ae.m - 1 and e.b_ub is None and ae.b_ub is not None):
            raise ValueError("ElasticChain: the problems do not have the elastic shapes")
        from . import _simplex_kernel as kernel

        self.parts = parts
        self.n = e.n
        self.rtol, self.atol = float(rtol), float(atol)
        rs = np.asarray(rs, dtype=float)
        cs = np.asarray(cs, dtype=float)
        if rs.shape != (e.m,) or cs.shape != (e.n,):
            raise ValueError("ElasticChain: rs and cs must have one entry per row / column")
        self._S = np.concatenate([rs, cs, [self.rtol, self.atol]])
        self._args = (e._F, e._I, ne._F, ne._I, ae._F, ae._I, self._S)
        self._chain = kernel.chain
        self._chain_batch = kernel.chain_batch
        self._chain_checked = kernel.chain_checked
        self._check: FloatArray | None = None
        for w in _warm_demands(e.m):  # compiles or loads the chain now, for both array kinds
            self.solve(w)

    def solve(self, w: FloatArray) -> tuple[FloatArray, int, int, int, float]:
        """Solve for ``b = rs * w``.

        Returns
        -------
        x : ndarray, shape (n,)
            ``cs * x`` of the phase answered (undefined unless ``status == 0``).
        phase : int
            The phase last solved: 0 ``exact``, 1 ``nearest`` (not solved to
            optimality), 2 ``at_error``.
        status : int
            Kernel status of that phase (0 optimal, 1 infeasible, >1 not settled: the
            caller should solve the phases one by one, with their fallbacks).
        iterations : int
            Dual simplex pivots, all phases.
        error : float
            ``e*`` (0 in phase 0).
        """
        out = np.empty(self.n)
        phase, st, it, err = self._chain(*self._args, w, out)
        return out, phase, st, it, err

    def set_check(
        self,
        lo: FloatArray,
        hi: FloatArray,
        D: FloatArray,
        tol: float,
        f_min: FloatArray,
        f_max: FloatArray,
        cert: float,
    ) -> None:
        """Install the acceptance tests of :meth:`solve_checked`.

        Met: ``lo <= out <= hi`` and ``max_i |(D out - w)_i| <= tol`` (``D``: (m, n)).
        Out of reach: ``y.w - h(y) > cert * (|y|.|w| + sum |h|)`` with ``h`` the most
        ``f_min <= x <= f_max`` make along ``y`` (``h_j = max(p_j f_min_j, p_j f_max_j)``,
        ``p = y D``) and ``y`` the ``nearest`` problem's row duals times ``rs``.
        """
        D = np.asarray(D, dtype=float)
        if D.shape != (self.parts[0].m, self.n):
            raise ValueError(f"set_check: D must be {(self.parts[0].m, self.n)}")
        parts = [lo, hi, D.ravel(), [tol], f_min, f_max, [cert]]
        self._check = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
        if self._check.shape != (4 * self.n + D.size + 2,):
            raise ValueError("set_check: lo, hi, f_min, f_max need one entry per column")

    def set_check_bounds(
        self, lo: FloatArray, hi: FloatArray, f_min: FloatArray, f_max: FloatArray
    ) -> None:
        """Change the bounds of the tests of :meth:`set_check` (called before), in place.

        The same as :meth:`set_check` with the other values unchanged, without building
        the packed vector again.
        """
        n, c = self.n, self._check
        k = 2 * n + self.parts[0].m * n + 1  # after lo, hi, D and tol
        c[:n] = lo
        c[n : 2 * n] = hi
        c[k : k + n] = f_min
        c[k + n : k + 2 * n] = f_max

    def solve_checked(self, w: FloatArray) -> tuple[FloatArray, int, int, int, float, int]:
        """:meth:`solve` and the tests of :meth:`set_check`, in one compiled call.

        Returns the values of :meth:`solve` and ``verdict``: 1 when phase 0 answered
        and passes the met test, 2 when phase 2 answered within ``lo, hi`` and the
        demand is certified out of reach, else 0.
        """
        out = np.empty(self.n)
        phase, st, it, err, verdict = self._chain_checked(*self._args, w, out, self._check)
        return out, phase, st, it, err, verdict

    def solve_many(
        self, W: FloatArray
    ) -> tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray, FloatArray, FloatArray]:
        """:meth:`solve` for each row of ``W`` (k, m), in order, in one compiled loop.

        Returns the same five values as :meth:`solve`, one row (or entry) per row of
        ``W`` (the answers are those of ``k`` calls of :meth:`solve` in turn), and the
        row duals ``y`` (k, m) of ``nearest`` at its optimum where ``exact`` was
        infeasible (zero elsewhere): ``(rs * y) . w`` exceeds what ``A x`` can make
        in that direction by ``e*``, a certificate the caller can check on its own.
        """
        k = W.shape[0]
        out = np.empty((k, self.n))
        phase = np.empty(k, dtype=np.int64)
        status = np.empty(k, dtype=np.int64)
        iters = np.empty(k, dtype=np.int64)
        errors = np.empty(k)
        duals = np.empty((k, self.parts[0].m))
        with compile_notice("simplex-batch", _KERNEL, "the LP batch loop", 4):
            self._chain_batch(
                *self._args,
                np.ascontiguousarray(W, dtype=float),
                out,
                phase,
                status,
                iters,
                errors,
                duals,
            )
        return out, phase, status, iters, errors, duals


def elastic_chain(
    exact: Prepared,
    nearest: Prepared,
    at_error: Prepared,
    rs: FloatArray,
    cs: FloatArray,
    rtol: float,
    atol: float,
) -> ElasticChain | None:
    """One compiled call for an LP and its elastic forms, when their backend has one.

    See :class:`ElasticChain` for the problems and the arguments.

    Returns
    -------
    ElasticChain or None
        None unless all three problems are prepared on the ``simplex`` kernel with the
        elastic shapes.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.solvers import LP, get_backend
    >>> highs = get_backend("highs")
    >>> lp = LP([1.0, 1.0], A_eq=[[1.0, -1.0]], b_eq=[0.0], lb=[0, 0], ub=[1, 1])
    >>> p = highs.prepare(lp)
    >>> elastic_chain(p, p, p, np.ones(1), np.ones(2), 0.0, 0.0) is None  # not the kernel
    True
    """
    try:
        return ElasticChain(exact, nearest, at_error, rs, cs, rtol, atol)
    except ValueError:
        return None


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

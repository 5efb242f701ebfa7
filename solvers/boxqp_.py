r"""Compiled box-QP backend: a primal active-set method warm-started from the last call.

For ``min 0.5 x'Px + q'x  s.t.  lb <= x <= ub`` with ``P`` positive definite (no
other rows) the method of :mod:`thrustalloc.solvers._boxqp_kernel` starts from the
previous solve's active set: a control loop whose demand moves a little each cycle
pays one factorisation of the free variables' block and one KKT check per call. The
kernel is compiled by numba on first use and cached on disk (numba is imported when
a problem is prepared, never by ``import thrustalloc``).

Answers are exact: every one returned has passed the KKT conditions of the box QP,
checked on the final point with its gradient computed anew, so the minimiser is the
unique one to round-off. A solve the kernel does not prove (iteration bound, a
factorisation that breaks down) is retried from a cold start, then handed to the
``fallback`` backend (DAQP by default, prepared on first need), which also takes
problems the kernel does not fit (equality or inequality rows).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .base import Backend, Prepared
from .jitcache import compile_notice
from .problems import LP, QP, FloatArray, SolverStatus
from .registry import get_backend, register

__all__ = ["BoxQpBackend"]

_KERNEL = str(Path(__file__).with_name("_boxqp_kernel.py"))  # the compiled source

_RAW = {0: "optimal", 1: "iteration limit", 2: "singular", 3: "not proven", 4: "bad input"}


class _BoxQpPrepared(Prepared):
    def __init__(self, backend: str, problem: LP | QP, settings: dict[str, Any]) -> None:
        super().__init__(backend, problem)
        settings = dict(settings)
        self._fallback_name = str(settings.pop("fallback"))
        max_iter = int(settings.pop("max_iter"))
        kkt_tol = float(settings.pop("kkt_tol"))
        dual_tol = float(settings.pop("dual_tol"))
        self._fallback_settings = settings  # the rest is for the fallback
        self._fallback: Prepared | None = None
        self.fallbacks = 0  # solves answered by the fallback backend
        #: Iterations of the last solve.
        self.iterations = -1
        self.kernel = self._build(problem, max_iter, kkt_tol, dual_tol)

    def _build(self, problem: LP | QP, max_iter: int, kkt_tol: float, dual_tol: float) -> bool:
        """Set up the compiled problem; False when the method does not apply."""
        if not isinstance(problem, QP) or problem.A_eq is not None or problem.A_ub is not None:
            return False
        from . import _boxqp_kernel as kernel  # imports numba

        n = problem.n
        at = kernel.layout(n)
        F = np.zeros(at["F"][1])
        iw = np.zeros(at["iw"][1], dtype=np.int64)

        def view(name: str) -> FloatArray:
            return F[slice(*at[name])]

        P = np.array(problem.P, dtype=float)
        view("H")[:] = (0.5 * (P + P.T)).ravel()
        view("q")[:] = problem.q
        view("lo")[:] = problem.lb
        view("hi")[:] = problem.ub
        F[0], F[1] = kkt_tol, dual_tol
        iw[0], iw[1] = n, max_iter
        iw[slice(*at["position"])] = -1  # no variable in the factor yet
        # the buffers of Prepared become views into the kernel's arrays
        self.cost, self.lb, self.ub = view("q"), view("lo"), view("hi")
        self._x = view("x")
        self._F, self._I = F, iw
        self._at = at
        self._solve_kernel = kernel.solve
        with compile_notice("boxqp", _KERNEL, "the box-QP kernel", 10):
            self._solve_kernel(F, iw)  # compiles or loads the kernel now
        iw[2] = 0
        return True

    @property
    def kernel_arrays(self) -> tuple[FloatArray, np.ndarray] | None:
        """The kernel's two state arrays ``(F, iw)`` (None when the kernel is not in use).

        For compiled code built on the kernel: ``cost``, ``lb``, ``ub`` and the
        answer are views into ``F``; the layout is
        :func:`~thrustalloc.solvers._boxqp_kernel.layout`.
        """
        return (self._F, self._I) if self.kernel else None

    def reset(self) -> None:
        """Forget the warm-start active set: the next solve starts cold."""
        self._cost_now = None
        if self.kernel:
            self._I[2] = 0
        if self._fallback is not None:
            self._fallback.reset()

    def run(self) -> int:
        """Solve the problem in the buffers with the kernel (one cold retry); a status code."""
        st = self._solve_kernel(self._F, self._I)
        if st != 0 and st != 4:  # not proven: once more from the cold start
            self._I[2] = 0
            st = self._solve_kernel(self._F, self._I)
        self.iterations = int(self._I[4])
        return int(st)

    def solve_x(self, *, q: Any = None, b_eq: Any = None) -> FloatArray | None:
        """A new cost only: the kernel, warm, and the proven answer or None."""
        if b_eq is not None or not self.kernel:
            return super().solve_x(q=q, b_eq=b_eq)
        if q is not None and q is not self.cost:
            np.copyto(self.cost, q, casting="unsafe")
        self._cost_now = None  # the snapshot of solve() is stale now
        st = self._solve_kernel(self._F, self._I)
        self.iterations = int(self._I[4])
        return self._x.copy() if st == 0 else None

    def _fallback_prepared(self) -> Prepared:
        if self._fallback is None:
            self._fallback = get_backend(self._fallback_name).prepare(
                self.problem, **self._fallback_settings
            )
        return self._fallback

    def _delegate(self) -> tuple[FloatArray | None, SolverStatus, int, str]:
        self.fallbacks += 1
        fb = self._fallback_prepared()
        sol = fb.solve(q=self.cost, b_eq=self.b_eq, b_ub=self.b_ub, lb=self.lb, ub=self.ub)
        x = None if sol.status is not SolverStatus.OPTIMAL else sol.x
        return x, sol.status, sol.iterations, f"{sol.raw_status} ({fb.backend})"

    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:  # noqa: ARG002
        # the buffers are the kernel's own: nothing to push, whatever changed
        if not self.kernel:
            return self._delegate()
        st = self.run()
        if st == 0:
            return self._x.copy(), SolverStatus.OPTIMAL, self.iterations, "optimal"
        if st == 4 and not np.all(self.lb <= self.ub):
            return None, SolverStatus.INFEASIBLE, 0, "infeasible bounds"
        return self._delegate()


class BoxQpBackend(Backend):
    """Compiled primal active-set box-QP solver, exact, warm-started (module docstring).

    Made for small dense strictly convex QPs whose only constraints are variable
    bounds, solved every control cycle with a new linear cost or new bounds (an
    iteration costs of order the square of the number of free variables).

    Settings: ``fallback`` (backend for what the kernel cannot settle or does not
    fit, default ``"daqp"``), ``max_iter`` (active-set iterations per call, default
    500), ``kkt_tol`` (the KKT check's tolerance on the gradient, relative to the
    scale of its terms, default 1e-9), ``dual_tol`` (a bound is released when its
    multiplier has the wrong sign beyond this, relative, default 1e-14); any other
    setting goes to the fallback.

    Examples
    --------
    >>> from thrustalloc.solvers import QP, get_backend
    >>> qp = QP([[2.0, 0.0], [0.0, 2.0]], [-2.0, 1.0], lb=[0.0, 0.0], ub=[0.5, 1.0])
    >>> get_backend("boxqp").prepare(qp).solve().x.tolist()  # min (x0-1)^2 + (x1+0.5)^2
    [0.5, 0.0]
    """

    name = "boxqp"
    kinds = frozenset({"qp"})
    requires = ("numba", "daqp")  # the kernel, the default fallback
    approximate: frozenset[str] = frozenset()
    install = "pip install numba daqp"
    defaults: ClassVar[dict[str, Any]] = {
        "fallback": "daqp",
        "max_iter": 500,
        "kkt_tol": 1e-9,
        "dual_tol": 1e-14,
    }

    def _prepare(self, problem: LP | QP, settings: dict[str, Any]) -> Prepared:
        return _BoxQpPrepared(self.name, problem, settings)


register(BoxQpBackend())

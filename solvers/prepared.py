"""The prepared problem: a neutral LP or QP set up once for one backend, solved many times.

A backend's :meth:`~thrustalloc.solvers.Backend.prepare` returns a :class:`Prepared`
problem; its subclasses implement ``_solve`` (see :mod:`thrustalloc.solvers.base` for
the rules every backend follows).
"""

from __future__ import annotations

import abc
from time import perf_counter
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.errors import BackendError, ThrustAllocError

from .problems import LP, QP, FloatArray, Solution, SolverStatus

__all__ = ["Prepared"]

_OPTIMAL = SolverStatus.OPTIMAL
_FAILED = SolverStatus.FAILED


class Prepared(abc.ABC):
    """A problem set up once for one backend and solved many times.

    Subclasses implement ``_solve``; this class keeps the current vectors in
    private, writable buffers, times the backend call, maps errors and builds the
    :class:`Solution`.

    Attributes
    ----------
    problem : LP or QP
        The problem this was prepared for (never modified).
    backend : str
        Name of the backend.
    kind : str
        ``"lp"`` or ``"qp"``.
    cost : ndarray
        Current linear cost (``c`` of an LP, ``q`` of a QP).
    b_eq, b_ub : ndarray or None
        Current right-hand sides (``None`` when the problem has no such rows).
    lb, ub : ndarray
        Current variable bounds.

    Notes
    -----
    The matrices (``P``, ``A_eq``, ``A_ub``) never change after preparation.  The
    vectors given to :meth:`solve` are copied into the buffers above (their shape is
    checked by the copy; values are not validated, to keep the hot path short).  The
    returned ``x`` is the backend's own, never clipped or projected: a bound violation
    of a backend shows in ``x`` and is for the caller to judge.

    Examples
    --------
    >>> from thrustalloc.solvers import LP, get_backend
    >>> lp = LP([1.0, 2.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0, 0], ub=[1, 1])
    >>> prepared = get_backend("simplex").prepare(lp)
    >>> prepared.kind, prepared.solve().x.tolist()
    ('lp', [1.0, 0.0])
    >>> prepared.set_bounds(ub=[0.25, 1.0])  # new bounds, nothing rebuilt
    >>> prepared.solve().x.tolist()
    [0.25, 0.75]
    """

    # bit flags telling ``_solve`` which vectors changed since the last call
    COST: ClassVar[int] = 1
    B_EQ: ClassVar[int] = 2
    B_UB: ClassVar[int] = 4
    LB: ClassVar[int] = 8
    UB: ClassVar[int] = 16
    ALL: ClassVar[int] = 31

    def __init__(self, backend: str, problem: LP | QP) -> None:
        self.problem = problem
        self.backend = backend
        self.kind = "lp" if isinstance(problem, LP) else "qp"
        self.n = problem.n
        self.cost: FloatArray = np.array(problem.c if self.kind == "lp" else problem.q)
        self.b_eq: FloatArray | None = None if problem.b_eq is None else np.array(problem.b_eq)
        self.b_ub: FloatArray | None = None if problem.b_ub is None else np.array(problem.b_ub)
        self.lb: FloatArray = np.array(problem.lb)
        self.ub: FloatArray = np.array(problem.ub)
        self._P: FloatArray | None = problem.P if isinstance(problem, QP) else None
        self._halfP: FloatArray | None = None if self._P is None else 0.5 * self._P
        self._nan = np.full(problem.n, np.nan)
        self._nan.setflags(write=False)
        self._cost_now: FloatArray | None = None
        self._pending = 0  # flags of vectors changed outside solve() (set_bounds)
        #: Certified bound on ``|x - x*|`` of the last answer (NaN: none); set by _solve.
        self.error_bound = np.nan

    def set_bounds(self, lb: ArrayLike | None = None, ub: ArrayLike | None = None) -> None:
        """Change the variable bounds for the following solves.

        Cheap: the vectors are copied into the buffers and handed to the backend with
        the next :meth:`solve` (as if given to it); nothing is prepared again. Values
        are not validated (``lb <= ub`` is the caller's to keep); equal bounds fix a
        variable.

        Parameters
        ----------
        lb, ub : array_like, shape (k,) with k <= n, optional
            New bounds of the first ``k`` variables (all of them when ``k = n``);
            ``None`` keeps the current ones.
        """
        if lb is not None:
            self.lb[: len(lb)] = lb
            self._pending |= 8
        if ub is not None:
            self.ub[: len(ub)] = ub
            self._pending |= 16

    # -- hot path -------------------------------------------------------------------------
    def solve(
        self,
        *,
        c: ArrayLike | None = None,
        q: ArrayLike | None = None,
        b_eq: ArrayLike | None = None,
        b_ub: ArrayLike | None = None,
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
    ) -> Solution:
        """Update the given vectors and solve.

        Parameters
        ----------
        c : array_like, optional
            New LP cost (LP only).
        q : array_like, optional
            New QP linear cost (QP only).
        b_eq, b_ub : array_like, optional
            New right-hand sides.
        lb, ub : array_like, optional
            New variable bounds.

        Returns
        -------
        Solution
            ``x`` is NaN-filled unless the backend produced one; ``objective`` is
            computed from ``x`` with the problem's own formula, when first read.

        Raises
        ------
        ValueError
            A vector has the wrong shape or does not exist in this problem kind.
        BackendError
            The backend raised an error of its own.
        """
        flags = self._pending
        if c is not None or q is not None:
            if (c if self.kind == "lp" else q) is None or (c is not None and q is not None):
                raise ValueError(
                    f"a {self.kind.upper()} takes {'c' if self.kind == 'lp' else 'q'} as cost"
                )
            np.copyto(self.cost, c if q is None else q, casting="unsafe")
            flags |= 1
        if b_eq is not None:
            if self.b_eq is None:
                raise ValueError("the problem has no equality rows")
            np.copyto(self.b_eq, b_eq, casting="unsafe")
            flags |= 2
        if b_ub is not None:
            if self.b_ub is None:
                raise ValueError("the problem has no inequality rows")
            np.copyto(self.b_ub, b_ub, casting="unsafe")
            flags |= 4
        if lb is not None:
            np.copyto(self.lb, lb, casting="unsafe")
            flags |= 8
        if ub is not None:
            np.copyto(self.ub, ub, casting="unsafe")
            flags |= 16
        if flags & 1 or self._cost_now is None:
            self._cost_now = self.cost.copy()  # the buffer changes with a later solve
        t0 = perf_counter()
        try:
            x, status, iterations, raw = self._solve(flags)
            self._pending = 0  # kept after an error: the next solve pushes the bounds again
        except ThrustAllocError:
            raise
        except Exception as exc:
            raise BackendError(f"{self.backend}: {type(exc).__name__}: {exc}") from exc
        elapsed = perf_counter() - t0
        if x is None:
            return Solution(self._nan, status, np.nan, iterations, elapsed, self.backend, raw)
        cost = self._cost_now
        half_p = self._halfP
        if half_p is None:
            return Solution(x, status, (cost, x), iterations, elapsed, self.backend, raw)
        return Solution(
            x,
            status,
            lambda: x @ (half_p @ x + cost),
            iterations,
            elapsed,
            self.backend,
            raw,
            self.error_bound,
        )

    def solve_x(
        self, *, q: ArrayLike | None = None, b_eq: ArrayLike | None = None
    ) -> FloatArray | None:
        """Fast path of :meth:`solve` for a new QP cost ``q`` or a new ``b_eq``.

        Returns the optimal ``x`` (as :meth:`solve` would), or ``None`` when the solve
        is not optimal; call :meth:`solve` for the status. No :class:`Solution` is
        built and nothing is timed. Backends with a cheaper way override it.
        """
        sol = self.solve(q=q, b_eq=b_eq)
        return sol.x if sol.status is _OPTIMAL else None

    def farkas(self) -> FloatArray | None:
        """After an infeasible solve, a certificate over the rows, if the backend has one.

        A vector ``y`` (one value per row, equality rows first) with
        ``y . b > max over the bounds of y . A x`` for some sign of ``y``: proof that
        no ``x`` within the bounds meets the rows. It is the caller's to check. The
        default has none (``None``).
        """
        return None

    def reset(self) -> None:
        """Forget every warm start: the next solve starts cold.

        Called by allocators after a solve whose answer they rejected, so that a
        backend that once saw a bad problem is not poisoned for the next one. The
        default only drops the cost snapshot (for backends that keep no state
        between solves); backends with a workspace override it.
        """
        self._cost_now = None

    @abc.abstractmethod
    def _solve(self, changed: int) -> tuple[FloatArray | None, SolverStatus, int, str]:
        """Push the changed vectors to the backend and solve.

        Parameters
        ----------
        changed : int
            Bit set of :attr:`COST`, :attr:`B_EQ`, :attr:`B_UB`, :attr:`LB`, :attr:`UB`:
            the buffers that changed since the previous call.

        Returns
        -------
        x : ndarray or None
            Primal solution (a fresh array the caller may keep), or ``None``.
        status : SolverStatus
            Mapped status.
        iterations : int
            Backend iterations, or -1.
        raw : str
            Backend's own status.
        """

    # -- helpers for subclasses -----------------------------------------------------------
    def _check_structure(self, finite_lb: np.ndarray, finite_ub: np.ndarray) -> None:
        """Refuse bound updates that change which bounds are finite.

        Backends that only build rows for the bounds finite at preparation call this
        after a bound update.
        """
        if not (
            np.array_equal(np.isfinite(self.lb), finite_lb)
            and np.array_equal(np.isfinite(self.ub), finite_ub)
        ):
            raise ValueError(
                f"{self.backend}: a bound changed between finite and infinite; "
                "prepare the problem again"
            )

    def __repr__(self) -> str:
        return f"<Prepared {self.kind.upper()} n={self.n} backend={self.backend!r}>"

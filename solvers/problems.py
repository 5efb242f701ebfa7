"""Neutral LP and QP problems and their solution.

Nothing here knows about thrusters: an allocator builds one of these problems, a
backend solves it.

Both problem kinds share the same constraint form::

    A_eq x  = b_eq
    A_ub x <= b_ub
    lb <= x <= ub

An LP minimises ``c @ x``; a QP minimises ``0.5 * x @ P @ x + q @ x``.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LP", "QP", "Solution", "SolverStatus", "stack_rows"]

FloatArray = NDArray[np.float64]


class SolverStatus(str, enum.Enum):
    """Outcome of one solve, common to every backend.

    Anything a backend reports that is not one of these becomes ``FAILED``.

    Examples
    --------
    >>> SolverStatus("optimal") is SolverStatus.OPTIMAL, SolverStatus.FAILED.value
    (True, 'failed')
    """

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    FAILED = "failed"


def _frozen(a: ArrayLike | None, name: str, shape: tuple[int, ...] | None) -> FloatArray | None:
    if a is None:
        return None
    arr = np.array(a, dtype=float)  # always a private copy
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, found {arr.shape}")
    if not np.all(np.isfinite(arr) | np.isinf(arr)) or np.any(np.isnan(arr)):
        raise ValueError(f"{name}: contains NaN")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class _Constraints:
    """Constraint block shared by :class:`LP` and :class:`QP` (validated, read-only)."""

    n: int
    A_eq: FloatArray | None = None
    b_eq: FloatArray | None = None
    A_ub: FloatArray | None = None
    b_ub: FloatArray | None = None
    lb: FloatArray | None = None
    ub: FloatArray | None = None

    def _check_constraints(self) -> None:
        n = self.n
        for a_name, b_name in (("A_eq", "b_eq"), ("A_ub", "b_ub")):
            a, b = getattr(self, a_name), getattr(self, b_name)
            if (a is None) != (b is None):
                raise ValueError(f"{a_name} and {b_name} must be given together")
            if a is not None:
                a = _frozen(a, a_name, None)
                if a.ndim != 2 or a.shape[1] != n:
                    raise ValueError(f"{a_name}: expected shape (m, {n}), found {a.shape}")
                object.__setattr__(self, a_name, a)
                object.__setattr__(self, b_name, _frozen(b, b_name, (a.shape[0],)))
        for name, fill in (("lb", -np.inf), ("ub", np.inf)):
            v = getattr(self, name)
            v = np.full(n, fill) if v is None else v
            object.__setattr__(self, name, _frozen(v, name, (n,)))
        if np.any(self.lb > self.ub):
            raise ValueError("lb > ub for some variable")

    @property
    def m_eq(self) -> int:
        """Number of equality rows."""
        return 0 if self.A_eq is None else self.A_eq.shape[0]

    @property
    def m_ub(self) -> int:
        """Number of inequality rows."""
        return 0 if self.A_ub is None else self.A_ub.shape[0]


@dataclass(frozen=True, eq=False)
class LP(_Constraints):
    """Linear programme ``min c @ x`` under the shared constraint form.

    Parameters
    ----------
    c : array_like, shape (n,)
        Cost vector.
    A_eq, b_eq, A_ub, b_ub, lb, ub : array_like, optional
        Constraints; bounds default to ``-inf`` / ``+inf``.

    Examples
    --------
    >>> from thrustalloc.solvers import get_backend
    >>> lp = LP([1.0, 2.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0, 0], ub=[1, 1])
    >>> lp.n, lp.m_eq
    (2, 1)
    >>> get_backend("simplex").prepare(lp).solve().x.tolist()
    [1.0, 0.0]
    """

    c: FloatArray = field(default=None)  # type: ignore[assignment]

    def __init__(
        self,
        c: ArrayLike,
        *,
        A_eq: ArrayLike | None = None,
        b_eq: ArrayLike | None = None,
        A_ub: ArrayLike | None = None,
        b_ub: ArrayLike | None = None,
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
    ) -> None:
        c_arr = _frozen(c, "c", None)
        if c_arr.ndim != 1:
            raise ValueError(f"c: expected a vector, found shape {c_arr.shape}")
        object.__setattr__(self, "n", c_arr.shape[0])
        object.__setattr__(self, "c", c_arr)
        rows = {"A_eq": A_eq, "b_eq": b_eq, "A_ub": A_ub, "b_ub": b_ub, "lb": lb, "ub": ub}
        for k, v in rows.items():
            object.__setattr__(self, k, v)
        self._check_constraints()


@dataclass(frozen=True, eq=False)
class QP(_Constraints):
    """Quadratic programme ``min 0.5 x @ P @ x + q @ x`` under the shared constraints.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Symmetric positive semidefinite cost matrix.
    q : array_like, shape (n,)
        Linear cost.
    A_eq, b_eq, A_ub, b_ub, lb, ub : array_like, optional
        Constraints; bounds default to ``-inf`` / ``+inf``.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.solvers import get_backend
    >>> qp = QP(np.eye(2), [0.0, 0.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0, 0], ub=[1, 1])
    >>> get_backend("daqp").prepare(qp).solve().x.tolist()
    [0.5, 0.5]
    """

    P: FloatArray = field(default=None)  # type: ignore[assignment]
    q: FloatArray = field(default=None)  # type: ignore[assignment]

    def __init__(
        self,
        P: ArrayLike,
        q: ArrayLike,
        *,
        A_eq: ArrayLike | None = None,
        b_eq: ArrayLike | None = None,
        A_ub: ArrayLike | None = None,
        b_ub: ArrayLike | None = None,
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
    ) -> None:
        q_arr = _frozen(q, "q", None)
        if q_arr.ndim != 1:
            raise ValueError(f"q: expected a vector, found shape {q_arr.shape}")
        n = q_arr.shape[0]
        P_arr = _frozen(P, "P", (n, n))
        if not np.allclose(P_arr, P_arr.T, rtol=0, atol=1e-12 * max(1.0, np.abs(P_arr).max())):
            raise ValueError("P: must be symmetric")
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "P", P_arr)
        object.__setattr__(self, "q", q_arr)
        rows = {"A_eq": A_eq, "b_eq": b_eq, "A_ub": A_ub, "b_ub": b_ub, "lb": lb, "ub": ub}
        for k, v in rows.items():
            object.__setattr__(self, k, v)
        self._check_constraints()


@dataclass(frozen=True, eq=False, init=False)
class Solution:
    """What a backend returns for one solve.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Primal solution (NaN-filled when the solve produced none).
    status : SolverStatus
        Mapped outcome.
    objective : float
        Objective value at ``x`` as the problem defines it (NaN when none). It may be
        given as a callable or as a pair ``(c, x)`` (the value ``c @ x``); it is then
        evaluated on first access only, which keeps its cost off a hot path that does
        not read it.
    iterations : int
        Iterations the backend reports (-1 when it reports none).
    solve_time : float
        Wall-clock seconds spent in the backend call, measured around it.
    backend : str
        Name of the backend (``"daqp"``, ``"cvxpy:CLARABEL"``, ...).
    raw_status : str
        The backend's own status, for diagnostics.
    error_bound : float
        Proven bound on ``|x - x*|_2``, the distance to the minimiser, when the answer
        was certified (see ``thrustalloc.solvers.polish``); NaN when it carries no
        certificate (an exact backend's own answer, or an approximate answer whose
        certificate failed: ``raw_status`` then says so).

    Examples
    --------
    >>> from thrustalloc.solvers import get_backend
    >>> lp = LP([1.0, 2.0], A_eq=[[1.0, 1.0]], b_eq=[1.0], lb=[0, 0], ub=[1, 1])
    >>> solution = get_backend("simplex").prepare(lp).solve()
    >>> solution.status.value, solution.objective, solution.backend
    ('optimal', 1.0, 'simplex')
    """

    x: FloatArray
    status: SolverStatus
    iterations: int
    solve_time: float
    backend: str
    raw_status: str
    error_bound: float

    def __init__(
        self,
        x: FloatArray,
        status: SolverStatus,
        objective: float | Callable[[], float] | tuple[FloatArray, FloatArray],
        iterations: int,
        solve_time: float,
        backend: str,
        raw_status: str = "",
        error_bound: float = np.nan,
    ) -> None:
        # straight into the instance dict: the frozen __setattr__ is slow on a hot path
        self.__dict__.update(
            x=x,
            status=status,
            _objective=objective,
            iterations=iterations,
            solve_time=solve_time,
            backend=backend,
            raw_status=raw_status,
            error_bound=error_bound,
        )

    @cached_property
    def objective(self) -> float:
        """Objective value at ``x`` (NaN when there is no solution)."""
        value = self._objective  # type: ignore[attr-defined]
        if value.__class__ is tuple:  # (c, x) of an LP
            return float(value[0] @ value[1])
        return float(value() if callable(value) else value)

    def __repr__(self) -> str:
        return (
            f"Solution(status={self.status.value}, objective={self.objective:.10g}, "
            f"iterations={self.iterations}, backend={self.backend!r}, x={self.x!r})"
        )


def stack_rows(problem: LP | QP) -> tuple[FloatArray, int, int]:
    """Stack ``A_eq`` over ``A_ub`` as one dense matrix.

    Parameters
    ----------
    problem : LP or QP
        The problem.

    Returns
    -------
    A : ndarray, shape (m_eq + m_ub, n)
        Equality rows first.
    m_eq, m_ub : int
        Row counts.
    """
    blocks = [a for a in (problem.A_eq, problem.A_ub) if a is not None]
    A = np.vstack(blocks) if blocks else np.zeros((0, problem.n))
    return np.ascontiguousarray(A, dtype=float), problem.m_eq, problem.m_ub

r"""Exact QP answers from approximate ones, accepted only with a checked certificate.

For a QP with bounds and equality rows (no inequality rows)

.. math::

    \min_x\; \tfrac12 x^\top P x + q^\top x
    \quad\text{s.t.}\quad A x = b,\; l \le x \le u

an interior-point or first-order solver stops near the minimiser ``x*`` but, when
``P`` is ill-conditioned, only to about ``sqrt(tol / lambda_min)``. Its answer is
still a good guess of which bounds hold at ``x*``. :class:`KktPolish` starts from that
guess and runs primal-dual active-set steps: fix the guessed bounds, solve the
remaining equality-constrained system exactly (one dense KKT solve), move the
variables that left their box to their bound and release the bounds whose multiplier
has the wrong sign, until the guess repeats.

Nothing is taken on the solvers' word. The answer is accepted only when the
certificate holds: with ``L = P x + q + A^T y`` and ``v_i`` the part of ``L_i`` that
breaks the optimality conditions (any ``L_i`` on a free variable, ``L_i < 0`` at a
lower bound, ``L_i > 0`` at an upper bound, plus the round-off of computing ``L``),
strong convexity on the null space of ``A`` (modulus ``mu``) gives

.. math::

    \lVert x - x^* \rVert_2 \le \lVert v \rVert_2 / \mu

for any ``x`` within the bounds that meets the rows. ``mu`` is the least eigenvalue of
``P`` on the null space of ``A``, computed once per problem; a singular ``P`` there
(``mu`` = 0) leaves nothing to certify. The bound, not the solver's status, decides.

Examples
--------
>>> import numpy as np
>>> from thrustalloc.solvers.polish import KktPolish
>>> P = np.array([[2.0, 0.0], [0.0, 2e-6]])
>>> polish = KktPolish(P)
>>> x, bound = polish.polish(np.array([0.9, 0.3]), q=np.array([-4.0, 1e-6]),
...                          lb=np.zeros(2), ub=np.ones(2))
>>> x.tolist(), bool(bound < 1e-12)
([1.0, 0.0], True)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .problems import FloatArray

__all__ = ["POLISH_TOL", "KktPolish"]

#: Largest accepted bound on ``|x - x*|_2``, relative to ``max(1, largest finite |bound|)``.
POLISH_TOL = 1e-7

#: Largest accepted equality-row residual, relative to ``max(1, |b|_inf)``.
ROW_TOL = 1e-11

_U = np.finfo(float).eps
_LONG = np.longdouble  # 64-bit significand on x86; plain double elsewhere (looser bound)
_U_LONG = float(np.finfo(_LONG).eps)


class KktPolish:
    """Active-set refinement and optimality certificate for one QP's matrices.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Symmetric cost matrix.
    A_eq : array_like, shape (m, n), optional
        Equality rows (none by default).
    tol : float, default :data:`POLISH_TOL`
        Largest accepted certified distance to the minimiser, relative to
        ``max(1, largest finite |bound|)``.
    max_steps : int, optional
        Active-set steps before giving up (default ``n + 10``).

    Attributes
    ----------
    mu : float
        Least eigenvalue of ``P`` on the null space of ``A_eq``, less its round-off;
        ``0`` when it is not positive (then :meth:`polish` certifies nothing).

    Examples
    --------
    >>> import numpy as np
    >>> bool(KktPolish(np.eye(3), A_eq=np.ones((1, 3))).mu > 0.99)
    True
    """

    def __init__(
        self,
        P: ArrayLike,
        A_eq: ArrayLike | None = None,
        *,
        tol: float = POLISH_TOL,
        max_steps: int | None = None,
    ) -> None:
        self.P = np.array(P, dtype=float)
        n = self.P.shape[0]
        self.A = np.zeros((0, n)) if A_eq is None else np.array(A_eq, dtype=float)
        self.n, self.m = n, self.A.shape[0]
        self.tol = float(tol)
        self.max_steps = n + 10 if max_steps is None else int(max_steps)
        self._P_long = self.P.astype(_LONG)
        self._A_long = self.A.astype(_LONG)
        self._absP = np.abs(self.P)
        self._absA = np.abs(self.A)
        self._c = max(float(np.mean(np.diag(self.P))), _U)  # the active-set test's scale
        self.mu = self._modulus()

    def _modulus(self) -> float:
        Z = np.eye(self.n)
        if self.m:
            _, s, vt = np.linalg.svd(self.A)
            rank = int(np.sum(s > s.max() * max(self.A.shape) * _U)) if s.size else 0
            Z = vt[rank:].T
        if Z.shape[1] == 0:
            return np.inf  # the rows fix x: any feasible x is the minimiser
        lam = float(np.linalg.eigvalsh(Z.T @ self.P @ Z).min())
        lam -= 10 * self.n * _U * float(np.linalg.norm(self.P, 2))
        return lam if lam > 0 else 0.0

    def polish(
        self,
        x: FloatArray,
        q: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        b_eq: FloatArray | None = None,
    ) -> tuple[FloatArray | None, float]:
        """Refine an approximate answer; return it only when certified.

        Parameters
        ----------
        x : ndarray, shape (n,)
            The approximate answer, the guess of the active bounds.
        q : ndarray, shape (n,)
            Linear cost.
        lb, ub : ndarray, shape (n,)
            Bounds (infinite ones allowed).
        b_eq : ndarray, shape (m,), optional
            Right-hand side of the equality rows.

        Returns
        -------
        x : ndarray or None
            The refined answer, within the bounds, or None when the certificate fails.
        bound : float
            Proven bound on ``|x - x*|_2`` of the refined point (``inf`` when none).
        """
        if not self.mu > 0 or not np.all(np.isfinite(x)):
            return None, np.inf
        b = np.zeros(0) if b_eq is None else np.asarray(b_eq, dtype=float)
        point = self._dual_steps(x, q, lb, ub, b)
        bound = np.inf if point is None else self.certify(*point, q, lb, ub, b)
        if not bound <= self._limit(lb, ub):  # the fast steps cycled: the safe ones
            point = self._primal_steps(np.clip(x, lb, ub), q, lb, ub, b)
            bound = np.inf if point is None else self.certify(*point, q, lb, ub, b)
        if point is not None and bound <= self._limit(lb, ub):
            return point[0], bound
        return None, bound

    def _limit(self, lb: FloatArray, ub: FloatArray) -> float:
        """The accepted bound: ``tol`` times ``max(1, largest finite |bound|)``."""
        ends = np.abs(np.concatenate([lb, ub]))
        return self.tol * max(1.0, float(np.max(ends[np.isfinite(ends)], initial=0.0)))

    def _dual_steps(
        self, x: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """Primal-dual active-set steps from the guess at ``x`` (fast; may cycle)."""
        lower, upper = self._guess(x, q, lb, ub)
        for _ in range(self.max_steps):
            point = self._solve_fixed(q, lb, ub, b, lower, upper)
            if point is None:
                return None
            z, y = point
            L = self.P @ z + q + self.A.T @ y
            new_lower, new_upper = self._sets(z, L, lb, ub, lower | upper)
            if (new_lower == lower).all() and (new_upper == upper).all():
                return np.clip(z, lb, ub), y
            lower, upper = new_lower, new_upper
        return None

    def _primal_steps(
        self, x: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """Primal active-set steps from ``x`` within the bounds (each lowers the cost)."""
        if self.m and np.max(np.abs(self.A @ x - b)) > ROW_TOL * max(1.0, np.max(np.abs(b))):
            return None  # no feasible start
        lower, upper = (x <= lb) | (lb == ub), (x >= ub) & (lb < ub)
        x = np.where(lower, lb, np.where(upper, ub, x))
        for _ in range(3 * self.n + 10):
            point = self._solve_fixed(q, lb, ub, b, lower, upper, x)
            if point is None:
                return None
            z, y = point
            d = z - x
            free = ~(lower | upper)
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(d < 0, (lb - x) / d, np.where(d > 0, (ub - x) / d, np.inf))
            room[~free] = np.inf
            j = int(np.argmin(room))
            if room[j] < 1.0:  # a bound blocks the step: hold it
                x = x + room[j] * d
                hit_lower = d[j] < 0
                x[j] = lb[j] if hit_lower else ub[j]
                lower[j], upper[j] = hit_lower, not hit_lower
                continue
            x = z
            L = self.P @ x + q + self.A.T @ y
            wrong = np.where(lower & (lb < ub), -L, 0.0) + np.where(upper, L, 0.0)
            k = int(np.argmax(wrong))
            if wrong[k] <= 0:
                return x, y
            lower[k] = upper[k] = False  # release the bound whose multiplier is wrong
        return None

    def certify(
        self,
        x: FloatArray,
        y: FloatArray,
        q: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        b_eq: FloatArray | None = None,
    ) -> float:
        """Proven bound on ``|x - x*|_2`` for ``x`` with row multipliers ``y``.

        Parameters
        ----------
        x : ndarray, shape (n,)
            A point; it must lie within the bounds (else the bound is ``inf``).
        y : ndarray, shape (m,)
            Multipliers of the equality rows (any values: wrong ones only loosen the
            bound).
        q, lb, ub, b_eq : ndarray
            As in :meth:`polish`.

        Returns
        -------
        float
            ``|v|_2 / mu`` (see the module docstring), or ``inf`` when ``x`` leaves the
            bounds, misses the rows by more than :data:`ROW_TOL` or ``mu`` is 0.

        Examples
        --------
        >>> import numpy as np
        >>> bound = KktPolish(np.eye(2)).certify(np.array([0.5, 0.0]), np.zeros(0),
        ...     q=np.array([-0.5, 1.0]), lb=np.zeros(2), ub=np.ones(2))
        >>> bool(bound < 1e-15)
        True
        """
        if not self.mu > 0 or np.any(x < lb) or np.any(x > ub):
            return np.inf
        if self.m:
            b = np.asarray(b_eq, dtype=float)
            if np.max(np.abs(self.A @ x - b)) > ROW_TOL * max(1.0, float(np.max(np.abs(b)))):
                return np.inf
        # L in extended precision, with a bound on its round-off: x and y are the
        # doubles given, so the certificate is about this very point
        xl, yl = x.astype(_LONG), np.asarray(y, dtype=_LONG)
        L = self._P_long @ xl + q.astype(_LONG) + self._A_long.T @ yl
        size = self._absP @ np.abs(x) + np.abs(q) + self._absA.T @ np.abs(y)
        err = (self.n + self.m + 2) * _U_LONG * size
        L = L.astype(float)
        at_lb, at_ub = x <= lb, x >= ub
        v = np.abs(L) + err  # a free variable: any L_i breaks the conditions
        v[at_lb] = np.maximum(0.0, err[at_lb] - L[at_lb])  # the true L_i may be below 0
        up = at_ub & ~at_lb
        v[up] = np.maximum(0.0, L[up] + err[up])
        v[at_lb & at_ub] = 0.0  # a fixed variable
        return float(np.linalg.norm(v)) / self.mu

    def _guess(
        self, x: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The bounds active at ``x``, by the active-set test on ``x`` and its gradient."""
        L = self.P @ x + q
        if self.m:  # row multipliers fitted on the variables inside their bounds
            span = np.where(np.isfinite(ub - lb), ub - lb, 1.0)
            inside = (x - lb > 1e-3 * span) & (ub - x > 1e-3 * span)
            if np.any(inside):
                y = np.linalg.lstsq(self.A[:, inside].T, -L[inside], rcond=None)[0]
                L = L + self.A.T @ y
        return self._sets(x, L, lb, ub, np.ones(self.n, dtype=bool))

    def _sets(
        self, x: FloatArray, L: FloatArray, lb: FloatArray, ub: FloatArray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Next active sets: ``lam + c (l - x) > 0`` at lower, ``lam + c (u - x) < 0`` at upper."""
        lam = np.where(active, L, 0.0)
        c = self._c
        lower = lam + c * (lb - x) > 0
        upper = (lam + c * (ub - x) < 0) & ~lower
        fixed = lb == ub
        lower |= fixed
        upper &= ~fixed
        return lower, upper

    def _solve_fixed(
        self,
        q: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        b: FloatArray,
        lower: np.ndarray,
        upper: np.ndarray,
        at: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray] | None:
        """The minimiser with the given bounds held, the others free (None if singular).

        The held variables take their bound, or their value in ``at`` when given.
        """
        z = np.where(lower, lb, np.where(upper, ub, 0.0)) if at is None else at.copy()
        free = ~(lower | upper)
        if not np.all(np.isfinite(z[~free])):
            return None
        k = int(free.sum())
        rhs_x = -(q[free] + self.P[np.ix_(free, ~free)] @ z[~free])
        if self.m:
            Af = self.A[:, free]
            K = np.block([[self.P[np.ix_(free, free)], Af.T], [Af, np.zeros((self.m, self.m))]])
            rhs = np.concatenate([rhs_x, b - self.A[:, ~free] @ z[~free]])
        else:
            K, rhs = self.P[np.ix_(free, free)], rhs_x
        try:
            sol = np.linalg.solve(K, rhs) if rhs.size else rhs
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(sol)):
            return None
        z[free] = sol[:k]
        return z, sol[k:]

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
has the wrong sign, until the guess repeats. Should those steps cycle (they can on a
``P`` that is not an M-matrix), primal active-set steps from the answer clipped to the
bounds take over: each lowers the cost, so they end. The steps and the certificate are
compiled (:mod:`thrustalloc.solvers._polish_kernel`, numba, cached on disk).

Nothing is taken on the solvers' word. The answer is accepted only when the
certificate holds: with ``L = P x + q + A^T y`` (compensated sums: as if in twice the
working precision, with a proven bound on the rest) and ``v_i`` the part of ``L_i`` that
breaks the optimality conditions (any ``L_i`` on a free variable, ``L_i < 0`` at a
lower bound, ``L_i > 0`` at an upper bound, plus the round-off of computing ``L``),
strong convexity on the null space of ``A`` (modulus ``mu``) gives

.. math::

    \lVert x - x^* \rVert_2 \le \lVert v \rVert_2 / \mu

for any ``x`` within the bounds that meets the rows (to :data:`ROW_TOL`). ``mu`` is
the least eigenvalue of ``P`` on the null space of ``A``, computed once per problem; a
singular ``P`` there (``mu`` = 0) leaves nothing to certify. The bound, not the
solver's status, decides.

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

from .jitcache import compile_notice
from .problems import FloatArray

__all__ = ["POLISH_TOL", "KktPolish"]

#: Largest accepted bound on ``|x - x*|_2``, relative to ``max(1, largest finite |bound|)``.
POLISH_TOL = 1e-7

#: Largest accepted equality-row residual, relative to ``max(1, |b|_inf)``.
ROW_TOL = 1e-11

_U = np.finfo(float).eps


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
        from . import _polish_kernel  # imports numba

        self._kernel = _polish_kernel
        self._no_rows = np.zeros(0)
        self._c = max(float(np.mean(np.diag(self.P))), _U)  # the active-set test's scale
        self.mu = self._modulus()
        with compile_notice("polish", _polish_kernel.__file__, "the KKT polish kernel", 15):
            # compiles or loads the kernel now, not on the first solve
            zero, one = np.zeros(n), np.ones(n)
            self.polish(zero, zero, -one, one, None if self.m == 0 else np.zeros(self.m))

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
        if not self.mu > 0 or not np.isfinite(x).all():
            return None, np.inf
        b = self._no_rows if b_eq is None else np.ascontiguousarray(b_eq, dtype=float)
        z, y = np.empty(self.n), np.empty(self.m)
        L = self._guess_gradient(x, q, lb, ub) if self.m else np.empty(self.n)  # box: kernel's
        bound, accepted = self._kernel.polish(
            self.P, q, self.A, b, lb, ub, x, L, self._c, self.max_steps, self.mu, ROW_TOL,
            self.tol, z, y,
        )  # fmt: skip
        return (z if accepted else None), float(bound)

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
        b = self._no_rows if b_eq is None else np.ascontiguousarray(b_eq, dtype=float)
        y = np.ascontiguousarray(y, dtype=float)
        return float(self._kernel.certify(self.P, q, self.A, b, lb, ub, x, y, self.mu, ROW_TOL))

    def _guess_gradient(
        self, x: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> FloatArray:
        """The gradient at ``x`` the first active-set test uses (rows: multipliers fitted)."""
        L = self.P @ x + q
        if self.m:  # row multipliers fitted on the variables inside their bounds
            span = np.where(np.isfinite(ub - lb), ub - lb, 1.0)
            inside = (x - lb > 1e-3 * span) & (ub - x > 1e-3 * span)
            if np.any(inside):
                y = np.linalg.lstsq(self.A[:, inside].T, -L[inside], rcond=None)[0]
                L = L + self.A.T @ y
        return L

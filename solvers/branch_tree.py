"""The compiled branch and bound of :class:`~thrustalloc.solvers.branch.SemiContinuous`.

:class:`CompiledTree` holds the node arrays of :mod:`thrustalloc.solvers._branch_kernel`
for one problem prepared on the ``simplex`` backend, allocated once (grown when a
larger node budget asks for it), and runs the search in chunks of nodes with a look at
the clock between them. Importing this module imports numba.
"""

from __future__ import annotations

from time import perf_counter

import numpy as np
from numpy.typing import NDArray

from . import _branch_kernel as kernel
from .base import Prepared
from .problems import SolverStatus

__all__ = ["CompiledTree"]

FloatArray = NDArray[np.float64]
#: ``(x, status, objective, bound, nodes)``.
Found = tuple[FloatArray | None, SolverStatus, float, float, int]


class CompiledTree:
    """The compiled search over one prepared problem (see the module notes).

    Parameters
    ----------
    lp : Prepared
        Prepared on the ``simplex`` backend, kernel in use (``lp.kernel_arrays``).
    cut_rows : int
        The last ``cut_rows`` inequality rows of ``lp`` are ``-max(a, 0) x <= -rhs``
        for its first ``cut_rows`` equality rows ``a``; the search sets ``rhs``.
    semi : int
        The first ``semi`` columns are the semi-continuous ones.
    """

    def __init__(self, lp: Prepared, cut_rows: int, semi: int) -> None:
        arrays = getattr(lp, "kernel_arrays", None)
        if arrays is None or lp.b_eq is None:
            raise ValueError("CompiledTree: needs equality rows on the simplex kernel")
        self.lp = lp
        self.F, self.iw = arrays
        self.n = n = semi
        A = np.asarray(lp.problem.A_eq, dtype=float)
        self.cuts = np.zeros((cut_rows, n + 1))
        self.cuts[:, :n] = A[:cut_rows, :n]
        self.bnd = np.zeros((3, n))
        self.ti, self.tf = np.zeros(6, dtype=np.int64), np.zeros(3 + n)
        # nonzero below SNAP counts as zero: a row value that small proves no firing
        self.tf[2] = 4.0 * n * kernel.SNAP * max(1.0, float(np.abs(A).max()))
        self._none = np.zeros((0, n), dtype=np.int8)
        self._alloc(256)
        # compile (or load) both kernels now, not on the first search of a control loop
        zero, one = np.zeros(n), np.ones(n)
        self.solve(np.zeros(lp.b_eq.shape[0]), zero, one, zero, None, 1e-9, 4, np.inf, (), 4)
        lp.reset()

    def _alloc(self, size: int) -> None:
        self.codes = np.zeros((size, self.n), dtype=np.int8)
        self.key, self.links = np.zeros(size), np.zeros((3, size), dtype=np.int64)

    def solve(
        self,
        b: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        least: FloatArray,
        cap: int | None,
        rtol: float,
        max_nodes: int,
        deadline: float,
        guesses: tuple[NDArray[np.bool_], ...],
        chunk: int,
    ) -> Found:
        """As :meth:`~thrustalloc.solvers.branch.SemiContinuous.solve`, in chunks of nodes.

        Returns
        -------
        tuple
            ``(x, status, objective, bound, nodes)``, the fields of a ``BranchResult``.
        """
        if perf_counter() > deadline:
            return None, SolverStatus.FAILED, np.inf, -np.inf, 0
        if self.key.shape[0] < max_nodes + 2:
            self._alloc(max_nodes + 2)
        bnd, n = self.bnd, self.n
        bnd[0], bnd[1], bnd[2] = lb, ub, least
        np.copyto(self.lp.b_eq, b)  # type: ignore[arg-type]
        self.cuts[:, n] = self.lp.b_eq[: self.cuts.shape[0]]  # type: ignore[index]
        self.ti[4] = -1 if cap is None else int(cap)
        self.tf[1] = rtol
        g = np.array(guesses, dtype=np.int8).reshape(-1, n) if guesses else self._none
        tree = (self.codes, self.key, self.links, self.ti, self.tf)
        kernel.start(self.F, self.iw, bnd, self.cuts, g, *tree)
        while True:
            st = kernel.step(self.F, self.iw, bnd, self.cuts, *tree, int(max_nodes), int(chunk))
            if st != kernel.MORE or perf_counter() > deadline:
                break
        self.lp.lb[:n], self.lp.ub[:n] = bnd[0], bnd[1]  # as given, for any later solve
        return self._result(st)

    def _result(self, st: int) -> Found:
        ti, nodes = self.ti, int(self.ti[3])
        best = float(self.tf[0])
        x = self.tf[3:].copy() if ti[5] else None
        open_bound = float(self.key[self.links[0, 0]]) if ti[0] > 0 else np.inf
        if st == kernel.DONE:
            if x is None:
                return None, SolverStatus.INFEASIBLE, np.inf, np.inf, nodes
            return x, SolverStatus.OPTIMAL, best, min(best, open_bound), nodes
        bound = min(best, open_bound if ti[0] > 0 else -np.inf)
        return x, SolverStatus.FAILED, best, bound, nodes

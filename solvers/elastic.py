r"""An LP and its elastic forms solved in one compiled call of the simplex kernel.

:class:`ElasticChain` runs an LP with equality rows and, when it is infeasible, its
elastic forms (least weighted L1 row error, then least cost at that error) in one
call of :mod:`thrustalloc.solvers._simplex_kernel`, on three problems prepared on the
``simplex`` backend (:mod:`thrustalloc.solvers.dualsimplex_`, which re-exports both
names). :func:`elastic_chain` builds one where the problems allow it.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .base import Prepared
from .jitcache import compile_notice
from .problems import FloatArray

__all__ = ["ElasticChain", "elastic_chain"]

_KERNEL = str(Path(__file__).with_name("_simplex_kernel.py"))  # the compiled source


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
        arrays = [getattr(p, "kernel_arrays", None) for p in parts]
        if any(a is None for a in arrays):
            raise ValueError("ElasticChain needs three problems prepared by the simplex kernel")
        e, ne, ae = parts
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
        m = e.m
        S = np.concatenate([rs, cs, [self.rtol, self.atol]])
        # the three problems, S, the checks of set_check and the results in one float
        # and one int array: the hot call unboxes four arguments, not eleven
        sizes = [F.size for F, _ in arrays] + [S.size, 4 * self.n + m * self.n + 4 + m, 6]
        fo = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        isz = [iw.size for _, iw in arrays]
        io = 11 + np.concatenate([[0], np.cumsum(isz)]).astype(np.int64)
        self._FB = np.zeros(int(fo[-1]))
        self._IB = np.zeros(int(io[-1]), dtype=np.int64)
        self._IB[:4] = io
        self._IB[4:11] = fo
        for k, p in enumerate(parts):
            p.rehome(self._FB[fo[k] : fo[k + 1]], self._IB[io[k] : io[k + 1]])
        self._S = self._FB[fo[3] : fo[4]]
        self._S[:] = S
        self._C = self._FB[fo[4] : fo[5]]
        self._R = self._FB[fo[5] : fo[6]]
        (eF, eI), (neF, neI), (aeF, aeI) = (p.kernel_arrays for p in parts)  # rehomed
        self._args = (eF, eI, neF, neI, aeF, aeI, self._S)
        self._chain = kernel.chain
        self._chain_packed = kernel.chain_packed
        self._chain_bounds = kernel.chain_bounds
        self._chain_packed_batch = kernel.chain_packed_batch
        self._check: FloatArray | None = None
        for w in _warm_demands(e.m):  # compiles or loads the chain now, for both array kinds
            self.solve(w)
        ro, rw = _warm_demands(self.n)  # and the bounds' call (read-only limits, band)
        self._chain_bounds(self._FB.copy(), self._IB, ro, ro, rw, rw)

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
        wv: FloatArray | None = None,
        near: tuple[float, float] = (0.0, np.inf),
    ) -> None:
        """Install the acceptance tests of :meth:`solve_checked`.

        Met: ``lo <= out <= hi`` and ``max_i |(D out - w)_i| <= tol`` (``D``: (m, n)).
        Out of reach: ``y.w - h(y) > cert * (|y|.|w| + sum |h|)`` with ``h`` the most
        ``f_min <= x <= f_max`` make along ``y`` (``h_j = max(p_j f_min_j, p_j f_max_j)``,
        ``p = y D``) and ``y`` the ``nearest`` problem's row duals times ``rs``.
        Nearest: with row weights ``wv`` (default 1) and ``near = (rtol, atol)``,
        the weighted L1 error ``e = sum_i wv_i |(D out - w)_i|`` is at most
        ``b + rtol * e + atol``, ``b = (y.w - h(y)) / max_i |y_i| / wv_i`` the lower
        bound on the least error that ``y`` proves (default: any error passes).
        """
        D = np.asarray(D, dtype=float)
        m = self.parts[0].m
        if D.shape != (m, self.n):
            raise ValueError(f"set_check: D must be {(m, self.n)}")
        wv = np.ones(m) if wv is None else wv
        parts = [lo, hi, D.ravel(), [tol], f_min, f_max, [cert], wv, near]
        check = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
        if check.shape != self._C.shape:
            raise ValueError("set_check: lo, hi, f_min, f_max, wv need one entry per column / row")
        self._C[:] = check
        self._check = self._C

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

    def set_bounds(
        self, f_min: FloatArray, f_max: FloatArray, lo: FloatArray, hi: FloatArray
    ) -> None:
        """New bounds of the three problems and of the tests of :meth:`set_check`, in one call.

        The first ``n`` variables get ``f_min / cs`` and ``f_max / cs``: the same as
        ``set_bounds`` on each problem (their other bounds unchanged) and
        :meth:`set_check_bounds` with ``lo, hi, f_min, f_max`` (after :meth:`set_check`).
        """
        self._chain_bounds(self._FB, self._IB, f_min, f_max, lo, hi)

    def solve_checked(self, w: FloatArray) -> tuple[FloatArray, int, int, int, float, int]:
        """:meth:`solve` and the tests of :meth:`set_check`, in one compiled call.

        Returns the values of :meth:`solve` and ``verdict``: 1 when phase 0 answered
        and passes the met test (variables with ``f_min = f_max`` in the tests are then
        at that value exactly, as for 2), 2 when phase 2 answered within ``lo, hi``, the demand
        is certified out of reach and the answer is nearest to the tolerance, 3 when
        all but the last hold, else 0. :attr:`certificate` then holds the bound and
        the error of :meth:`set_check`'s nearest test.
        """
        out = np.empty(self.n)
        verdict, it = self._chain_packed(self._FB, self._IB, w, out)
        R = self._R
        return out, int(R[0]), int(R[1]), it, float(R[2]), verdict

    def call(self, w: FloatArray, out: FloatArray) -> tuple[int, int]:
        """:meth:`solve_checked` into ``out``, returning only ``(verdict, iterations)``.

        The hot path's form: phase, status and ``e*`` are in :attr:`results`.
        """
        return self._chain_packed(self._FB, self._IB, w, out)

    def hot_call(self) -> Callable[[FloatArray, FloatArray], tuple[int, int]]:
        """:meth:`call` by its cheapest entry: ``f(w, out)`` for a read-only float64 ``w``.

        The compiled version for those argument types, called past numba's dispatcher
        (which types every argument again on each call: a quarter of a microsecond);
        the dispatcher itself when that version is not compiled yet. Only for a
        read-only C-contiguous float64 ``w`` of shape (m,) and ``out`` of shape (n,).
        """
        w = _warm_demands(self.parts[0].m)[1]
        return self._entry(self._chain_packed, w, np.empty(self.n))

    def bounds_call(self) -> Callable[[FloatArray, FloatArray, FloatArray, FloatArray], None]:
        """:meth:`set_bounds` by its cheapest entry, as :meth:`hot_call` gives :meth:`call`.

        ``f(f_min, f_max, lo, hi)``: only for C-contiguous float64 arrays of shape (n,),
        ``f_min`` and ``f_max`` read-only, ``lo`` and ``hi`` writable.
        """
        ro, rw = _warm_demands(self.n)
        return self._entry(self._chain_bounds, ro, ro, rw, rw)

    def _entry(self, kernel: Any, *args: Any) -> Callable[..., Any]:
        """``kernel`` bound to the packed problems, compiled for ``args``' types: its entry.

        Numba's dispatcher itself when that version is not compiled yet.
        """
        from numba import typeof

        sig = tuple(typeof(a) for a in (self._FB, self._IB, *args))
        compiled = kernel.overloads.get(sig)
        return partial(kernel if compiled is None else compiled.entry_point, self._FB, self._IB)

    def call_many(self, W: FloatArray) -> tuple[FloatArray, np.ndarray, np.ndarray, FloatArray]:
        """:meth:`call` for each row of ``W`` (k, m), in order, in one compiled loop.

        Returns ``(out, verdicts, iterations, results)``: row ``k`` of each is what
        :meth:`call` gives for ``W[k]`` after the calls for the rows before it (the
        answer, the verdict, the pivots, and ``results[k]`` = phase, status, ``e*``
        and the :attr:`certificate` bound and error, NaN where not checked).
        """
        k = W.shape[0]
        out = np.empty((k, self.n))
        verdicts = np.empty(k, dtype=np.int64)
        iters = np.empty(k, dtype=np.int64)
        results = np.empty((k, 5))
        with compile_notice("simplex-batch-checked", _KERNEL, "the LP batch loop", 4):
            self._chain_packed_batch(
                self._FB,
                self._IB,
                np.ascontiguousarray(W, dtype=float),
                out,
                verdicts,
                iters,
                results,
            )
        return out, verdicts, iters, results

    def nearest_duals(self) -> tuple[FloatArray]:
        """The row duals of ``nearest`` at its last basis, times ``rs``: ``(y,)``.

        After a solve that reached phase 1 or 2, ``y`` in the units of ``w`` bounds the
        least row error from below (see :meth:`set_check`).
        """
        from . import _simplex_kernel as kernel

        F, iw = self.parts[1].kernel_arrays
        m = self.parts[0].m
        y = np.empty(m)
        kernel.row_duals(F, iw, y)
        return ((y * self._S[:m]),)

    @property
    def results(self) -> tuple[int, int, float]:
        """``(phase, status, e*)`` of the last :meth:`call` or :meth:`solve_checked`."""
        R = self._R
        return int(R[0]), int(R[1]), float(R[2])

    @property
    def certificate(self) -> tuple[float, float]:
        """``(bound, error)`` of the last checked solve (NaN unless phase 2 was checked)."""
        return float(self._R[3]), float(self._R[4])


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

r"""The allocator's own verdict on a command: the one check every answer goes through.

Whatever produced a command (a closed form, a solver backend, a fallback), the
allocator judges it here before it gets a status. :meth:`Verdict.judge` returns one of
the :class:`Check` codes:

``MET``
    Finite, one value per thruster, every thrust inside the *current*
    ``[f_min, f_max]`` (to ``LIMIT_RTOL * f_max``) and the achieved wrench equal to the
    request to the allocator's stated tolerance (:data:`WRENCH_RTOL` times the
    layout's wrench scale, unless the allocator states its own).
``OUT_OF_REACH``
    Finite and inside the limits, the wrench is not met, and an independent check
    confirms that *no* thrusts inside the limits meet it: a separating direction
    ``y`` with

    .. math::

        y \cdot C > h(y) = \sum_i \max(y \cdot d_i\, f_{min,i},\; y \cdot d_i\, f_{max,i})
                    = \max_{f_{min} \le F \le f_{max}} y \cdot D F

    by a margin above round-off. The candidates tried are the unit axes ``±e_j``,
    ``W_v^2 (C - D F)`` (exact for the weighted least-squares nearest point),
    ``W_v\,\mathrm{sign}(C - D F)`` (the L1 one) and ``W_v^2 C``. When none separates,
    the caller's ``reach`` function (a small feasibility LP on a backend independent of
    the one that answered) settles it.
``MISSED``
    Within limits but the wrench is not met and the demand is not shown out of reach.
``OUT_OF_LIMITS``, ``NOT_FINITE``, ``WRONG_SHAPE``
    What they say.

Only ``MET`` (status ``optimal``) and ``OUT_OF_REACH`` (status ``saturated``) are
answers an allocator that claims the limits may return.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import LIMIT_RTOL, limit_band, limit_violations
from thrustalloc.config import ThrusterConfig

__all__ = ["CERT_RTOL", "WRENCH_RTOL", "Check", "Verdict", "wrench_scale"]

FloatArray = NDArray[np.float64]

#: Demand met: ``max_j |(D F - C)_j| <= WRENCH_RTOL * wrench_scale(config)``.
WRENCH_RTOL = 1e-8

#: A separating direction certifies "out of reach" when ``y.C - h(y)`` exceeds
#: ``CERT_RTOL`` times the sum of the magnitudes that make it up.
CERT_RTOL = 1e-10


class Check(enum.IntEnum):
    """Outcome of :meth:`Verdict.judge` (see the module docstring)."""

    MET = 0
    OUT_OF_REACH = 1
    MISSED = 2
    OUT_OF_LIMITS = 3
    NOT_FINITE = 4
    WRONG_SHAPE = 5


_MET = (Check.MET, "")
#: The attributes of a verdict that depend on the limits beyond the band.
_ROWS = frozenset(("row_max", "row_min", "row_mag", "reach"))


def wrench_scale(config: ThrusterConfig) -> float:
    """The layout's wrench scale: ``max |D| * max f_max`` (N, N·m).

    The largest wrench component one thruster at full thrust can make; tolerances on
    the achieved wrench are relative to it.
    """
    return float(np.abs(config.D).max() * config.f_max.max())


#: What ``reach`` returns: ``None`` when undecided, else (in_reach, thrusts or None, note).
ReachResult = tuple[bool, "FloatArray | None", str] | None


def _rows(X: FloatArray) -> FloatArray:
    """``X`` as a C-contiguous float array (the compiled row loops read rows)."""
    return np.ascontiguousarray(X, dtype=np.float64)


class Verdict:
    """The check of one allocator, built from its layout, current limits and tolerance.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (``D`` and the names).
    f_min, f_max : ndarray, shape (n,)
        The allocator's current limits (read, not copied: the allocator owns them and
        builds a new :class:`Verdict` when they change).
    row_weights : ndarray, shape (6,), optional
        ``W_v``: weights of the wrench rows in the certificate directions and in an
        L2 tolerance (default 1).
    tol : float, optional
        Largest wrench error of a met demand. Default ``WRENCH_RTOL * wrench_scale``.
    norm : {"inf", "2"}
        ``"inf"``: ``max_j |(D F - C)_j| <= tol`` (default). ``"2"``:
        ``||W_v (D F - C)||_2 <= tol`` (the ``qp`` allocator's stated tolerance).
    """

    def __init__(
        self,
        config: ThrusterConfig,
        f_min: FloatArray,
        f_max: FloatArray,
        *,
        row_weights: FloatArray | None = None,
        tol: float | None = None,
        norm: str = "inf",
    ) -> None:
        self.config = config
        self.n = config.n
        self.D = np.array(config.D)
        self.f_min = f_min
        self.f_max = f_max
        self._slack = LIMIT_RTOL * config.f_max  # of the band, kept for with_limits
        self.lo, self.hi = limit_band(config.f_max, f_min, f_max, self._slack)
        self.wv = np.ones(6) if row_weights is None else np.asarray(row_weights, float)
        self.wv2 = self.wv**2
        self.scale = wrench_scale(config)
        self.tol = WRENCH_RTOL * self.scale if tol is None else float(tol)
        if norm not in ("inf", "2"):
            raise ValueError(f"norm must be 'inf' or '2', not {norm!r}")
        self.l2 = norm == "2"
        self._tol2 = self.tol**2
        self._shape = (self.n,)
        # thrusts larger than this could overflow a wrench or a sum: treated as not finite
        self._safe = 1e300 / (self.n * max(1.0, float(np.abs(self.D).max())))
        self._2n = 2 * self.n
        self._ones = np.ones(self.n)

    #: What depends on the limits beyond the band: computed when first read
    #: (:meth:`_limit_rows`), so a change of limits costs only the band.
    _LAZY = frozenset(("row_max", "row_min", "row_mag", "reach", "_parts", "_f2"))

    def __getattr__(self, name: str) -> Any:
        # only for attributes not set yet: the limit rows, computed once per verdict
        if name in Verdict._LAZY:
            self._limit_rows()
            return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _limit_rows(self) -> None:
        """``h(+e_j)`` and ``-h(-e_j)``: the largest and smallest value of row ``j`` of ``D F``.

        Also ``row_mag`` (the scale of row ``j``) and ``reach``, the largest magnitude
        of any attainable wrench component.
        """
        d = self.__dict__
        f_min, f_max = self.f_min, self.f_max
        if "_parts" not in d:  # [max(D, 0); min(D, 0); |D|] and a buffer for [f_max, f_min]
            D = self.D
            d["_parts"] = np.vstack([np.maximum(D, 0), np.minimum(D, 0), np.abs(D)])
            d["_f2"] = np.empty((self.n, 2))
        F = d["_f2"]
        F[:, 0] = f_max
        F[:, 1] = f_min
        if F[:, 1].min() >= 0:  # push-only limits: the row sums are one matrix product
            P = np.dot(d["_parts"], F)  # (18, 2)
            row_max = P[:6, 0] + P[6:12, 1]
            row_min = P[6:12, 0] + P[:6, 1]
            row_mag = P[12:, 0] + P[12:, 1]
        else:
            Dp, Dm = self.D * f_max, self.D * f_min
            row_max = np.maximum(Dp, Dm).sum(axis=1)
            row_min = np.minimum(Dp, Dm).sum(axis=1)
            row_mag = np.abs(Dp).sum(axis=1) + np.abs(Dm).sum(axis=1)
        d.update(
            row_max=row_max,
            row_min=row_min,
            row_mag=row_mag,
            # row_max >= row_min, so the largest magnitude is at one of their ends
            reach=max(float(row_max.max()), -float(row_min.min())),
        )

    def with_limits(self, f_min: FloatArray, f_max: FloatArray) -> Verdict:
        """The same verdict for other limits (what depends on the layout is kept).

        Cheap: the band of thrusts within limits; the limit rows come when first read.
        """
        new = object.__new__(Verdict)
        d = self.__dict__.copy()
        for key in _ROWS if "reach" in d else ():  # the limit rows, set together
            del d[key]
        lo, hi = limit_band(self.config.f_max, f_min, f_max, self._slack)
        d.update(f_min=f_min, f_max=f_max, lo=lo, hi=hi)
        new.__dict__ = d
        return new

    # ------------------------------------------------------------------ hot path
    def judge(
        self,
        x: FloatArray,
        wrench: FloatArray,
        reach: Callable[[FloatArray], ReachResult] | None = None,
    ) -> tuple[Check, str]:
        """Judge the command ``x`` (N) for the demand ``wrench``.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Thrusts.
        wrench : ndarray, shape (6,)
            The demand the thrusts answer (finite).
        reach : callable, optional
            ``reach(wrench)`` -> ``(in_reach, thrusts, note)`` or ``None``: the
            independent feasibility check used when no cheap certificate settles a
            wrench that is not met.

        Returns
        -------
        check : Check
        detail : str
            Empty for ``MET``; otherwise what was found.
        """
        if self.met(x, wrench):
            return _MET
        if x.__class__ is not np.ndarray or x.shape != self._shape:
            shape = getattr(x, "shape", None)
            return Check.WRONG_SHAPE, f"expected {self.n} thrusts, found shape {shape}"
        return self._not_met(x, wrench, reach)

    def met(self, x: FloatArray, wrench: FloatArray) -> bool:
        """The hot-path test: True exactly when :meth:`judge` would return ``MET``."""
        if x.__class__ is not np.ndarray or x.shape != self._shape:
            return False
        # limits first (a comparison is False for NaN and never warns), then the wrench
        # of bounded thrusts (no overflow, no inf * 0)
        if (
            np.count_nonzero(np.less_equal(self.lo, x))
            + np.count_nonzero(np.less_equal(x, self.hi))
            != self._2n
        ):
            return False
        r = self.D @ x
        r -= wrench
        if self.l2:
            r *= self.wv
            return bool(r @ r <= self._tol2)
        np.abs(r, out=r)
        return not np.count_nonzero(r > self.tol)

    def packed(self, scale: FloatArray) -> FloatArray:
        """The constants of :meth:`met` for the compiled form, thrusts ``scale * u``.

        See :func:`~thrustalloc.allocators._qp_kernel.scaled_met` (the layout).
        """
        parts = [scale, self.lo, self.hi, self.D.ravel(), self.wv, [self.tol, float(self.l2)]]
        return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])

    # ------------------------------------------------------------------ slow path
    def _not_met(
        self,
        x: FloatArray,
        wrench: FloatArray,
        reach: Callable[[FloatArray], ReachResult] | None,
    ) -> tuple[Check, str]:
        with np.errstate(all="ignore"):
            bad = int(np.count_nonzero(~(np.abs(x) <= self._safe)))
            if bad:
                return Check.NOT_FINITE, (
                    f"{bad} of {self.n} thrusts are not finite or beyond the float range"
                )
            if not ((x >= self.lo) & (x <= self.hi)).all():
                return Check.OUT_OF_LIMITS, self.limit_message(x)
            return self._out_of_reach_or_missed(x, wrench, reach)

    def _out_of_reach_or_missed(
        self,
        x: FloatArray,
        wrench: FloatArray,
        reach: Callable[[FloatArray], ReachResult] | None,
    ) -> tuple[Check, str]:
        residual = self.D @ x - wrench
        err = self.error(residual)
        what = f"weighted wrench error {err:.6g} N" if self.l2 else f"wrench error {err:.6g}"
        if self.out_of_reach(wrench, residual):
            return Check.OUT_OF_REACH, what
        if reach is not None:
            found = reach(wrench)
            if found is not None:
                in_reach, _, note = found
                if not in_reach:
                    return Check.OUT_OF_REACH, f"{what} ({note})"
                return Check.MISSED, (
                    f"wrench error {err:.3g} above the tolerance {self.tol:.3g}, "
                    f"and the demand is within reach ({note})"
                )
        return Check.MISSED, (
            f"wrench error {err:.3g} above the tolerance {self.tol:.3g}, "
            "and no check shows the demand out of reach"
        )

    def error(self, residual: FloatArray) -> float:
        """The wrench error in the norm of the tolerance."""
        if self.l2:
            return float(np.linalg.norm(self.wv * residual))
        return float(np.abs(residual).max())

    def limit_message(self, x: FloatArray) -> str:
        """``""`` when every thrust is inside the current limits, else each breach."""
        return limit_violations(self.config, x, self.f_min, self.f_max)

    def separates(self, y: FloatArray, wrench: FloatArray) -> Any:
        """True when ``y.C > h(y)`` by more than round-off: ``C`` is out of reach.

        One ``y`` and ``C`` (shape (6,): a bool), or one per row (shape (k, 6): an array).
        """
        p = y @ self.D
        h = np.maximum(p * self.f_min, p * self.f_max)
        margin = np.vecdot(y, wrench) - h.sum(axis=-1)
        size = np.vecdot(np.abs(y), np.abs(wrench)) + np.abs(h).sum(axis=-1)
        found = np.isfinite(margin) & (margin > CERT_RTOL * size)
        return bool(found) if found.ndim == 0 else found

    def out_of_reach(self, wrench: FloatArray, residual: FloatArray | None = None) -> bool:
        """Cheap certificates that no thrusts inside the limits make ``wrench``.

        Parameters
        ----------
        wrench : ndarray, shape (6,)
            The demand.
        residual : ndarray, shape (6,), optional
            ``D F - C`` of a candidate answer; its directions are tried too.
        """
        tol = CERT_RTOL * (self.row_mag + np.abs(wrench))
        if np.any(wrench - self.row_max > tol) or np.any(self.row_min - wrench > tol):
            return True
        candidates = []
        if residual is not None:  # the nearest point's own directions first
            gap = -residual  # C - D F
            sign = np.sign(gap)
            candidates += [self.wv2 * gap, self.wv * sign]
            # the L1 dual lives on the rows the nearest point misses
            big = np.abs(gap) > 1e-3 * np.abs(gap).max()
            if not big.all():
                candidates.append(self.wv * sign * big)
        candidates.append(self.wv2 * wrench)
        return any(self.separates(y, wrench) for y in candidates if np.any(y))

    # ------------------------------------------------------------------ many rows
    def met_rows(
        self, T: FloatArray, W: FloatArray, err: FloatArray | None = None
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], FloatArray]:
        """:meth:`met` for the rows of ``T`` (k, n) and ``W`` (k, 6), in one compiled pass.

        ``err`` (k,), when given, gets each row's largest residual ``max_j |(D F - C)_j|``.

        Returns
        -------
        met : ndarray of bool, shape (k,)
            Rows inside the limits (finite) whose wrench is met.
        inside : ndarray of bool, shape (k,)
            Rows inside the limits.
        residual : ndarray, shape (6, k)
            ``D F - C`` of each row.
        """
        from thrustalloc.allocators._rows_kernel import met_rows  # numba, one pass

        k = T.shape[0]
        met, inside = np.empty((2, k), dtype=bool)
        R = np.empty((k, 6))
        with np.errstate(all="ignore"):
            E = np.empty(0) if err is None else err
            met_rows(_rows(T), _rows(W), self.packed(self._ones), met, inside, R, E)
        return met, inside, R.T

    def out_of_reach_rows(
        self, W: FloatArray, R: FloatArray, extra: FloatArray | None = None
    ) -> NDArray[np.bool_]:
        """:meth:`out_of_reach` (the cheap certificates) for the rows of ``W``, vectorised.

        ``R`` (6, k) is the residual of each row's answer (its directions are tried, as
        :meth:`out_of_reach` tries them); ``extra`` (k, 6), optional, are more candidate
        directions (a solver's dual values), held to the same test: ``y . C`` above the
        most the thrusters make along ``y``.
        """
        with np.errstate(all="ignore"):  # huge rows overflow here; they are not certified by it
            tol = CERT_RTOL * (self.row_mag + np.abs(W))
            found = np.any(W - self.row_max > tol, axis=1) | np.any(self.row_min - W > tol, axis=1)
            gap = -R.T  # C - D F
            candidates = [self.wv**2 * W, self.wv**2 * gap, self.wv * np.sign(gap)]
            if extra is not None:
                candidates.append(extra)
            for Y in candidates:
                found |= self.separates(Y, W) & np.any(Y != 0, axis=1)
        return found

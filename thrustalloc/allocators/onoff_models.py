"""The prepared problems of the ``onoff`` allocator, built once per allocator.

Columns ``[u (n), z (n)]`` (duty cycles, valve binaries) and, for the nearest-impulse
problems, elastic columns ``s+ (6), s- (6)`` on the demand rows. Rows: the six demand
rows ``M u (- s+ + s-) = b``; ``u - z <= 0``; ``u - mu z >= 0`` (its lower bound is
``-inf`` for a thruster its limits hold on below the minimum); ``sum z <= K`` with a cap;
and, in the least-fuel-at-the-least-error problem, ``sum (s+ + s-) <= e``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocators.ontimes import MODES
from thrustalloc.errors import OptionError
from thrustalloc.numeric import number
from thrustalloc.solvers import LP
from thrustalloc.solvers.branch import SemiContinuous
from thrustalloc.solvers.highs_milp_ import MILP, PreparedMILP

__all__ = ["OnOffModels", "check_choices", "gap", "gap_text", "seconds"]

FloatArray = NDArray[np.float64]


def gap(value: float, bound: float, floor: float) -> float:
    """Relative gap ``(value - bound) / max(|value|, floor)``, 0 when the bound meets it.

    Examples
    --------
    >>> gap(2.0, 1.5, 1e-12), gap(2.0, 2.5, 1e-12)
    (0.25, 0.0)
    """
    if not math.isfinite(value) or math.isnan(bound):
        return math.inf
    return max(0.0, value - bound) / max(abs(value), floor)


def gap_text(gap: float) -> str:
    """How a gap that breaks the promise is told.

    Examples
    --------
    >>> gap_text(0.0123)
    'gap 0.0123 above mip_gap'
    """
    return f"gap {gap:.3g} above mip_gap"


def seconds(value: object, what: str) -> float:
    """A positive finite number of seconds, or OptionError naming ``what``.

    Examples
    --------
    >>> seconds(0.1, "period")
    0.1
    """
    v = number(value, f"onoff: {what} (s)", OptionError, allow_inf=True, allow_nan=True)
    if not (math.isfinite(v) and v > 0):
        raise OptionError(f"onoff: {what} must be a positive number of seconds, found {value!r}")
    return v


def check_choices(
    n: int, mode: object, max_firing: object, mip_gap: object, warm_start: object
) -> tuple[str, int | None, float, bool]:
    """The ``mode``, ``max_firing``, ``mip_gap`` and ``warm_start`` options, checked.

    Raises
    ------
    OptionError
        One line naming the option, the value found and what to give.

    Examples
    --------
    >>> check_choices(16, "bang", 4, 1e-6, True)
    ('bang', 4, 1e-06, True)
    """
    if mode not in MODES:
        raise OptionError(f"onoff: unknown mode {mode!r}; valid: {', '.join(MODES)}")
    if max_firing is not None and (
        isinstance(max_firing, bool)
        or not isinstance(max_firing, (int, np.integer))
        or not 1 <= max_firing <= n
    ):
        raise OptionError(
            f"onoff: max_firing must be an integer in [1, {n}], found {max_firing!r}"
        )
    gap_ = float(mip_gap) if isinstance(mip_gap, (int, float)) else math.nan
    if isinstance(mip_gap, bool) or not 0 <= gap_ < 1:
        raise OptionError(f"onoff: mip_gap must be a number in [0, 1), found {mip_gap!r}")
    if not isinstance(warm_start, bool):
        raise OptionError(f"onoff: warm_start must be True or False, found {warm_start!r}")
    return str(mode), None if max_firing is None else int(max_firing), gap_, warm_start


@dataclass(eq=False)
class OnOffModels:
    """The problems: exact MILP, least error, least fuel at an error, relaxation, B&B.

    Build with :meth:`build`; ``set_limits`` pushes bounds into the MILPs and the
    relaxation (the branch-and-bound searches take theirs per call): ``branch`` over
    the relaxation, ``near_bb`` and ``fuel_bb`` over its elastic forms (columns
    ``[u, s+, s-]``, the least error; the least fuel with ``sum s`` bounded by its one
    inequality row).
    """

    exact: PreparedMILP
    nearest: PreparedMILP
    fuel: PreparedMILP
    relax: PreparedMILP
    branch: SemiContinuous
    near_bb: SemiContinuous
    fuel_bb: SemiContinuous
    n: int
    capped: bool

    @property
    def err_row(self) -> int:
        """Index of the error row of :attr:`fuel`."""
        return 6 + 2 * self.n + int(self.capped)

    @classmethod
    def build(
        cls, M: FloatArray, cost: FloatArray, mu: FloatArray, cap: int | None, mip_gap: float
    ) -> OnOffModels:
        """Prepare every problem for the scaled rows ``M`` (6, n) and fuel ``cost``."""
        n = M.shape[1]
        eye = np.eye(n)
        rows = [np.hstack([M, np.zeros((6, n))]), np.hstack([eye, -eye])]
        rows.append(np.hstack([eye, -np.diag(mu)]))
        lo = [np.zeros(6), np.full(n, -np.inf), np.zeros(n)]
        hi = [np.zeros(6), np.zeros(n), np.full(n, np.inf)]
        if cap is not None:
            rows.append(np.r_[np.zeros(n), np.ones(n)][None, :])
            lo.append([-np.inf])
            hi.append([float(cap)])
        A, rl, rh = np.vstack(rows), np.concatenate(lo), np.concatenate(hi)
        ints = np.r_[np.zeros(n, bool), np.ones(n, bool)]
        opts = {"mip_rel_gap": 0.5 * mip_gap}
        c, lb, ub = np.r_[cost, np.zeros(n)], np.zeros(2 * n), np.ones(2 * n)
        exact = MILP(c, A, rl, rh, lb, ub, ints).prepare(**opts)
        E = np.zeros((A.shape[0], 12))
        E[:6, :6], E[:6, 6:] = -np.eye(6), np.eye(6)
        Ae = np.hstack([A, E])
        err = np.r_[np.zeros(2 * n), np.ones(12)]
        lbe, ube = np.r_[lb, np.zeros(12)], np.r_[ub, np.full(12, np.inf)]
        inte = np.r_[ints, np.zeros(12, bool)]
        nearest = MILP(err, Ae, rl, rh, lbe, ube, inte).prepare(**opts)
        Ac = np.vstack([Ae, err[None, :]])
        fuel = MILP(
            np.r_[c, np.zeros(12)], Ac, np.r_[rl, -np.inf], np.r_[rh, 0.0], lbe, ube, inte
        ).prepare(**opts)
        zero6, none = np.zeros(6), np.zeros(n, bool)
        relax = MILP(cost, M, zero6, zero6, np.zeros(n), np.ones(n), none).prepare()
        lp = LP(cost, A_eq=M, b_eq=zero6, lb=np.zeros(n), ub=np.ones(n))
        branch = SemiContinuous.prepare(lp, "simplex")
        Me, s = np.hstack([M, -np.eye(6), np.eye(6)]), np.ones(12)
        lo_e, hi_e = np.zeros(n + 12), np.r_[np.ones(n), np.full(12, np.inf)]
        near_lp = LP(np.r_[np.zeros(n), s], A_eq=Me, b_eq=zero6, lb=lo_e, ub=hi_e)
        fuel_lp = LP(
            np.r_[cost, 0 * s],
            A_eq=Me,
            b_eq=zero6,
            A_ub=[np.r_[np.zeros(n), s]],
            b_ub=[0.0],
            lb=lo_e,
            ub=hi_e,
        )
        near_bb = SemiContinuous.prepare(near_lp, "simplex", semi=n)
        fuel_bb = SemiContinuous.prepare(fuel_lp, "simplex", semi=n)
        return cls(exact, nearest, fuel, relax, branch, near_bb, fuel_bb, n, cap is not None)

    @property
    def mips(self) -> tuple[PreparedMILP, ...]:
        """The three MILPs."""
        return (self.exact, self.nearest, self.fuel)

    def set_limits(
        self, lo_u: FloatArray, hi_u: FloatArray, link_lo: FloatArray, cap: int | None
    ) -> None:
        """Duty bounds, the minimum-on rows' lower bounds and the cap, into every problem."""
        n = self.n
        cols, link = np.arange(n), np.arange(6 + n, 6 + 2 * n)
        for p in self.mips:
            p.set_cols(cols, lo_u, hi_u)
            p.set_rows(link, link_lo, np.full(n, np.inf))
            if cap is not None:
                p.set_rows([6 + 2 * n], [-np.inf], [float(cap)])
        self.relax.set_cols(cols, lo_u, hi_u)

    def reset(self) -> None:
        """Forget every warm start (after a solver error)."""
        for p in (*self.mips, self.relax):
            p.reset()

r"""What a thruster layout can do: controllability, failures and the attainable wrench set.

The questions of a design review, answered from ``D`` and the thrust limits alone:

* does the layout control all six degrees of freedom with push-only thrusters
  (:func:`~thrustalloc.diagnostics.positive_span`), and which single and double
  thruster failures keep that (:func:`failure_tolerance`);
* how large a torque and force it can make along each body axis
  (:func:`axis_extremes`: the support function of the attainable set, and the largest
  *pure* wrench along the axis, found by linear programming);
* how large a wrench it can make in *every* direction (:func:`inscribed_ball`);
* how all of that changes as the centre of mass moves (:func:`com_sweep`).

The attainable set is the zonotope :math:`Z = \\{D F : f_{min} \\le F \\le f_{max}\\}`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from math import comb
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.diagnostics import (
    MAX_HYPERPLANES,
    cdop,
    characteristic_length,
    positive_span_lp,
    resolve_length,
    subset_rank,
)
from thrustalloc.errors import OptionError
from thrustalloc.facets import (
    BallSummary,
    FacetSweep,
    facet_sweep,
    failure_spans,
    survivors,
)

__all__ = [
    "AXES",
    "BALL_RTOL",
    "AxisExtremes",
    "CheckReport",
    "ComSweepPoint",
    "FailureTolerance",
    "InscribedBall",
    "axis_extremes",
    "characteristic_length",
    "check_layout",
    "com_sweep",
    "failure_tolerance",
    "inscribed_ball",
    "support_function",
]

FloatArray = NDArray[np.float64]

#: The 12 signed body axes of the wrench space, in the order reports list them.
AXES = tuple(f"{s}{label}" for label in WRENCH_LABELS for s in "+-")

_UNITS = ("N·m",) * 3 + ("N",) * 3

#: Inscribed-ball radii below this fraction of the widest slab of the zonotope are zero.
BALL_RTOL = 1e-12


# --------------------------------------------------------------------------- helpers
def support_function(config: ThrusterConfig, directions: ArrayLike) -> FloatArray:
    r"""Support function of the attainable wrench set along each direction.

    .. math::

        h_Z(u) = \max_{f_{min} \le F \le f_{max}} u^T D F
               = \sum_i \max(u^T h_i f_{min,i},\ u^T h_i f_{max,i})

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    directions : array_like, shape (6,) or (k, 6)
        Directions ``u`` in wrench space (not normalised here).

    Returns
    -------
    ndarray, shape () or (k,)
        ``h_Z(u)``, in the units of ``u^T C`` (N·m and N per unit of ``u``).
    """
    u = np.asarray(directions, dtype=float)
    if u.shape[-1:] != (6,) or u.ndim > 2:
        raise OptionError(f"directions: expected shape (6,) or (k, 6), found {u.shape}")
    proj = u @ config.D  # (..., n)
    return np.maximum(proj * config.f_min, proj * config.f_max).sum(axis=-1)


# --------------------------------------------------------------------------- axes
@dataclass(frozen=True)
class AxisExtremes:
    r"""The largest wrench component along one signed body axis.

    Attributes
    ----------
    axis : str
        ``"+Tx"`` ... ``"-Fz"``.
    unit : str
        ``"N·m"`` or ``"N"``.
    support : float
        Largest value of that component over all attainable wrenches, the other five
        components free (the support function :math:`h_Z(\\pm e_k)`).
    pure : float or None
        Largest value of that component with the other five components exactly zero
        (a linear programme). ``None`` when no attainable wrench has the other five
        components zero (possible only with ``f_min > 0``).
    """

    axis: str
    unit: str
    support: float
    pure: float | None


def axis_extremes(config: ThrusterConfig) -> list[AxisExtremes]:
    """Support-function and pure-wrench extremes along the 12 signed body axes.

    The pure extremes solve, for each axis ``k`` and sign ``s``,
    ``max t  s.t.  D F = s t e_k,  f_min <= F <= f_max`` with the HiGHS backend of
    :mod:`thrustalloc.solvers` (one prepared LP, 12 solves).

    Returns
    -------
    list of AxisExtremes
        In the order of :data:`AXES`.
    """
    from thrustalloc.solvers import LP, SolverStatus, get_backend

    n = config.n
    eye = np.eye(6)
    support = support_function(config, np.concatenate([eye, -eye]))
    # variables [F (n), w (6)] with D F - w = 0; free w_k, the other w_j fixed at 0
    a_eq = np.hstack([config.D, -eye])
    lb = np.concatenate([config.f_min, np.zeros(6)])
    ub = np.concatenate([config.f_max, np.zeros(6)])
    prepared = get_backend("highs").prepare(
        LP(np.zeros(n + 6), A_eq=a_eq, b_eq=np.zeros(6), lb=lb, ub=ub)
    )
    out = []
    for k in range(6):
        for sign in (1.0, -1.0):
            c = np.zeros(n + 6)
            c[n + k] = -sign  # maximise sign * w_k
            lo, hi = lb.copy(), ub.copy()
            lo[n + k], hi[n + k] = -np.inf, np.inf
            sol = prepared.solve(c=c, lb=lo, ub=hi)
            pure = -sol.objective if sol.status is SolverStatus.OPTIMAL else None
            j = k if sign > 0 else 6 + k
            out.append(
                AxisExtremes(
                    axis=f"{'+' if sign > 0 else '-'}{WRENCH_LABELS[k]}",
                    unit=_UNITS[k],
                    support=float(support[j]) + 0.0,  # + 0.0: never a negative zero
                    pure=None if pure is None else float(pure) + 0.0,
                )
            )
    return out


# --------------------------------------------------------------------------- ball
@dataclass(frozen=True)
class InscribedBall:
    r"""The largest wrench ball inside the attainable set.

    Wrenches are compared in the scaled norm :math:`\lVert [T/L;\ F] \rVert` (N).
    Every wrench with :math:`\lVert T/L \rVert^2 + \lVert F \rVert^2 \le r^2` is
    attainable within the thrust limits.

    Attributes
    ----------
    radius : float
        ``r`` about the zero wrench, N (0 when zero is on the boundary or outside: the
        layout does not positively span, is rank deficient, or ``f_min > 0`` keeps zero
        out of reach; radii below ``BALL_RTOL`` times the widest slab count as 0).
    radius_about_centre : float
        The same about the zonotope's centre ``D (f_min + f_max) / 2``, N: the
        symmetric reach around the mid-thrust wrench.
    length : float
        ``L``, m.
    torque_radius : float
        ``r L``: every pure torque up to this norm is attainable, N·m.
    normal : list of float
        Unit normal (scaled coordinates ``[T/L, F]``) of the facet closest to zero.
    facets : int
        Number of facet-normal pairs examined (5-subsets of thrusters of rank 5).
    """

    radius: float
    radius_about_centre: float
    length: float
    torque_radius: float
    normal: list[float] = field(default_factory=list)
    facets: int = 0


def _rank(config: ThrusterConfig) -> int:
    return int(subset_rank(config, np.arange(config.n)[None, :])[0])


def inscribed_ball(
    config: ThrusterConfig,
    *,
    length: float | None = None,
    scheduler: Any = None,
    progress: bool | None = None,
) -> InscribedBall:
    r"""Largest ball of scaled wrenches ``[T/L, F]`` inside the attainable set.

    The attainable set is a zonotope; its facets are parallel to hyperplanes spanned by
    5 linearly independent columns of ``D``, so it is the intersection of the slabs
    :math:`-h_Z(-n) \le n^T x \le h_Z(n)` over those normals. The ball of radius ``r``
    about a point ``p`` is inside iff
    :math:`r \le \min_n \min(h_Z(n) - n^T p,\ h_Z(-n) + n^T p)`. The C(n, 5) normals
    come from batched SVDs over chunks of 5-column sets (:mod:`thrustalloc.facets`; 4368
    for 16 thrusters, 7.6 million for 64), so memory stays bounded.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    length : float, optional
        ``L``, m. Default: :func:`characteristic_length` (the RMS torque arm).
    scheduler, progress
        Where the facet chunks run and whether to show progress
        (:func:`thrustalloc.parallel.map_chunks`).

    Returns
    -------
    InscribedBall
    """
    L = resolve_length(config, length)
    if _rank(config) < 6 or config.n < 6:
        return InscribedBall(0.0, 0.0, L, 0.0, [], 0)
    sweep = facet_sweep(config, length=L, scheduler=scheduler, progress=progress)
    return _ball_from(sweep.ball, L)


def _radius(s: BallSummary) -> float:
    # round-off: depths within BALL_RTOL of the widest slab are zero (origin on a facet)
    return float(s.depth) if s.facets and s.depth > BALL_RTOL * s.widest else 0.0


def _ball_from(s: BallSummary, L: float) -> InscribedBall:
    r = _radius(s)
    return InscribedBall(
        radius=r,
        radius_about_centre=float(s.half) if s.facets else 0.0,
        length=L,
        torque_radius=r * L,
        normal=[] if s.normal is None else [float(x) for x in s.normal],
        facets=s.facets,
    )


# --------------------------------------------------------------------------- failures
@dataclass(frozen=True)
class FailureTolerance:
    """Which thruster failures keep 6-DOF push-only control (positive span).

    Attributes
    ----------
    single_tolerated, single_not_tolerated : list of str
        Thrusters whose loss alone keeps / breaks positive span.
    double_tolerated, double_not_tolerated : list of (str, str)
        Pairs of thrusters, likewise.
    """

    single_tolerated: list[str]
    single_not_tolerated: list[str]
    double_tolerated: list[tuple[str, str]]
    double_not_tolerated: list[tuple[str, str]]


def failure_tolerance(
    config: ThrusterConfig, *, scheduler: Any = None, progress: bool | None = None
) -> FailureTolerance:
    """Test positive span after every single and every double thruster failure.

    All of them come from one pass over the layout's facet table
    (:func:`thrustalloc.facets.failure_spans`) and one batched rank test. Past
    ``MAX_HYPERPLANES`` facets (more than 48 thrusters) one linear programme per
    failure set is faster, and is used instead.
    """
    if comb(config.n, 5) > MAX_HYPERPLANES:
        return _tolerance_by_lp(config)
    sweep = _sweep(config, 1.0, spans=True, scheduler=scheduler, progress=progress)
    return _tolerance(config, sweep)


def _tolerance_by_lp(config: ThrusterConfig) -> FailureTolerance:
    names, n = config.names, config.n
    out: list[list[Any]] = []
    for failed in (1, 2):
        lost, keep = survivors(n, failed)
        ok = [positive_span_lp(config, k) for k in keep] if n - failed >= 1 else []
        label = [names[r[0]] if failed == 1 else (names[r[0]], names[r[1]]) for r in lost]
        out += [[x for x, o in zip(label, ok) if o], [x for x, o in zip(label, ok) if not o]]
    return FailureTolerance(*out)


def _sweep(config: ThrusterConfig, L: float, **kwargs: Any) -> FacetSweep:
    return facet_sweep(config, length=L, **kwargs)


def _tolerance(config: ThrusterConfig, sweep: FacetSweep) -> FailureTolerance:
    names, n = config.names, config.n
    single, double = failure_spans(config, sweep)
    pairs = [(a, b) for a in range(n) for b in range(a + 1, n)]
    lost = range(n) if n > 1 else range(0)  # losing the only thruster is not listed
    return FailureTolerance(
        [names[t] for t in lost if single[t]],
        [names[t] for t in lost if not single[t]],
        [(names[a], names[b]) for a, b in pairs if double[a, b]],
        [(names[a], names[b]) for a, b in pairs if not double[a, b]],
    )


def _spans(config: ThrusterConfig, rank: int, sweep: FacetSweep) -> bool:
    """Positive span of the whole layout from a sweep with ``spans=True``."""
    return rank == 6 and config.n >= 7 and not sweep.one_sided


# --------------------------------------------------------------------------- com sweep
@dataclass(frozen=True)
class ComSweepPoint:
    """The layout's measures with the centre of mass moved by ``offset`` along an axis.

    ``support`` lists :func:`support_function` along the 12 signed axes (order of
    :data:`AXES`); ``ball_radius`` is :attr:`InscribedBall.radius` with the sweep's
    fixed ``L``.
    """

    axis: str
    offset: float
    com: list[float]
    rank: int
    positive_span: bool
    cdop: float
    ball_radius: float
    support: list[float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "axis": self.axis,
            "offset": self.offset,
            "com": self.com,
            "rank": self.rank,
            "positive_span": self.positive_span,
            "cdop": self.cdop,
            "ball_radius": self.ball_radius,
            "support": dict(zip(AXES, self.support)),
        }


def com_sweep(
    config: ThrusterConfig,
    axis: str | int,
    offsets: Iterable[float] | ArrayLike,
    *,
    length: float | None = None,
    scheduler: Any = None,
    progress: bool | None = None,
) -> list[ComSweepPoint]:
    """Feasibility, CDOP and attainable set as the centre of mass moves along one axis.

    Rank and positive span cannot change: about a new centre ``c`` the torque is
    ``T - c x F``, an invertible linear map of the wrench, so the attainable set moves by
    that map. They are reported as a check. CDOP, the inscribed ball (in the fixed
    scaled norm) and the torque extremes do change.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (its ``com`` is the reference point).
    axis : {"x", "y", "z"} or {0, 1, 2}
        Body axis along which the centre of mass moves.
    offsets : array_like
        Displacements from ``config.com``, m.
    length : float, optional
        ``L`` of the inscribed ball, m, held fixed over the sweep (default: the RMS
        torque arm of the unmoved layout), so radii are comparable.
    scheduler, progress
        Where the facet chunks run and whether to show progress.

    The moved layouts' facets are the unmoved ones mapped by the shift
    (:func:`thrustalloc.facets.shift_matrix`): one pass over the facet table serves
    every offset.
    """
    k = _axis_index(axis)
    L = resolve_length(config, length)
    shifts = [np.eye(3)[k] * off for off in _offsets(offsets)]
    sweep = _sweep(config, L, spans=True, shifts=shifts, scheduler=scheduler, progress=progress)
    return _com_points(config, axis, shifts, sweep, L)


def _offsets(offsets: Iterable[float] | ArrayLike) -> FloatArray:
    offs = np.asarray(offsets, dtype=float).ravel()
    if offs.size == 0 or not np.all(np.isfinite(offs)):
        raise OptionError(f"com offsets: expected finite numbers, found {offs.tolist()}")
    return offs


def _com_points(
    config: ThrusterConfig,
    axis: str | int,
    shifts: list[FloatArray],
    sweep: FacetSweep,
    L: float,
) -> list[ComSweepPoint]:
    k = _axis_index(axis)
    spans = _spans(config, _rank(config), sweep)
    eye = np.eye(6)
    dirs = np.stack([s * eye[j] for j in range(6) for s in (1.0, -1.0)])
    out = []
    for delta, ball in zip(shifts, sweep.shifted):
        com = np.array(config.com, dtype=float) + delta
        moved = config.with_com(com)
        rank = _rank(moved)
        out.append(
            ComSweepPoint(
                axis="xyz"[k],
                offset=float(delta[k]),
                com=com.tolist(),
                rank=rank,
                positive_span=spans and rank == 6,
                cdop=cdop(moved),
                ball_radius=_radius(ball) if rank == 6 and config.n >= 6 else 0.0,
                support=support_function(moved, dirs).tolist(),
            )
        )
    return out


def _axis_index(axis: str | int) -> int:
    if isinstance(axis, str) and axis.lower() in ("x", "y", "z"):
        return "xyz".index(axis.lower())
    if isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < 3:
        return int(axis)
    raise OptionError(f"axis {axis!r}: expected x, y or z")


# the report of ``thrustalloc check`` lives in its own module; re-exported here
from thrustalloc.layout_report import CheckReport, check_layout  # noqa: E402

"""The inscribed wrench ball: how large a wrench a layout makes in every direction."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import layout_rank, resolve_length
from thrustalloc.facets import BallSummary, facet_sweep

__all__ = ["BALL_RTOL", "InscribedBall", "ball_from_summary", "ball_radius", "inscribed_ball"]

#: Inscribed-ball radii below this fraction of the widest slab of the zonotope are zero.
BALL_RTOL = 1e-12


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
    come from batched SVDs over chunks of 5-column sets (``thrustalloc.facets``; 4368
    for 16 thrusters, 7.6 million for 64), so memory stays bounded.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    length : float, optional
        ``L``, m. Default: ``characteristic_length`` (the RMS
        torque arm).
    scheduler, progress
        Where the facet chunks run and whether to show progress
        (:func:`thrustalloc.parallel.map_chunks`).

    Returns
    -------
    InscribedBall

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> ball = ta.inscribed_ball(config)
    >>> round(ball.radius, 5), ball.facets
    (0.0506, 1536)
    """
    L = resolve_length(config, length)
    if layout_rank(config) < 6 or config.n < 6:
        return InscribedBall(0.0, 0.0, L, 0.0, [], 0)
    sweep = facet_sweep(config, length=L, scheduler=scheduler, progress=progress)
    return ball_from_summary(sweep.ball, L)


def ball_radius(s: BallSummary) -> float:
    """The inscribed-ball radius a facet summary gives, N (scaled wrench norm).

    Parameters
    ----------
    s : BallSummary
        From a facet sweep (``facet_sweep``).

    Returns
    -------
    float
        The smallest facet depth; 0 when there is no facet or the depth is within
        ``BALL_RTOL`` of the widest slab (round-off: the origin on a facet).

    Examples
    --------
    >>> ball_radius(BallSummary(depth=0.5, widest=2.0, facets=3))
    0.5
    >>> ball_radius(BallSummary(depth=1e-15, widest=2.0, facets=3))
    0.0
    """
    # round-off: depths within BALL_RTOL of the widest slab are zero (origin on a facet)
    return float(s.depth) if s.facets and s.depth > BALL_RTOL * s.widest else 0.0


def ball_from_summary(s: BallSummary, L: float) -> InscribedBall:
    """The :class:`InscribedBall` of a layout of rank 6 from its facet summary.

    Parameters
    ----------
    s : BallSummary
        The full layout's facets, from ``facet_sweep``.
    L : float
        ``L`` of the sweep, m.

    Returns
    -------
    InscribedBall
    """
    r = ball_radius(s)
    return InscribedBall(
        radius=r,
        radius_about_centre=float(s.half) if s.facets else 0.0,
        length=L,
        torque_radius=r * L,
        normal=[] if s.normal is None else [float(x) for x in s.normal],
        facets=s.facets,
    )

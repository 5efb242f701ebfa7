"""The report of ``thrustalloc check``: every measure of :mod:`thrustalloc.analysis` at once.

:func:`check_layout` makes one pass over the layout's facet table
(``thrustalloc.facets.facet_sweep``) for the inscribed ball, the ball after each
single failure, positive span after every single and double failure and the balls of
a centre-of-mass sweep, and adds rank, CDOP, ``||pinv(D)||_F`` and the axis extremes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.analysis.attainable import AxisExtremes, axis_extremes
from thrustalloc.analysis.ball import InscribedBall, ball_from_summary, ball_radius
from thrustalloc.analysis.com import ComSweepPoint, axis_index, checked_offsets, com_points
from thrustalloc.analysis.tolerance import (
    FailureTolerance,
    sweep_positive_span,
    tolerance_from_sweep,
)
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import (
    cdop,
    layout_rank,
    pinv_amplification,
    resolve_length,
    subset_rank,
)
from thrustalloc.facets import FACET_CHUNK, BallSummary, facet_sweep, survivors

__all__ = ["CheckReport", "check_layout"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CheckReport:
    """Everything ``thrustalloc check`` reports about one layout (see the README)."""

    names: list[str]
    rank: int
    positive_span: bool
    cdop: float
    pinv_frobenius: float
    failures: FailureTolerance
    axes: list[AxisExtremes]
    ball: InscribedBall
    single_failure_ball_radius: dict[str, float]
    com_sweep: list[ComSweepPoint] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary with the keys documented in the README."""
        out: dict[str, Any] = {
            "thrusters": self.names,
            "rank": self.rank,
            "positive_span": self.positive_span,
            "cdop": self.cdop,
            "pinv_frobenius": self.pinv_frobenius,
            "single_failures_tolerated": self.failures.single_tolerated,
            "single_failures_not_tolerated": self.failures.single_not_tolerated,
            "double_failures_tolerated": [list(p) for p in self.failures.double_tolerated],
            "double_failures_not_tolerated": [list(p) for p in self.failures.double_not_tolerated],
            "axis_extremes": [
                {"axis": a.axis, "unit": a.unit, "support": a.support, "pure": a.pure}
                for a in self.axes
            ],
            "inscribed_ball": {
                "radius": self.ball.radius,
                "radius_about_centre": self.ball.radius_about_centre,
                "length": self.ball.length,
                "torque_radius": self.ball.torque_radius,
                "normal": self.ball.normal,
                "centre": "origin",
            },
            "single_failure_ball_radius": self.single_failure_ball_radius,
        }
        if self.com_sweep is not None:
            out["com_sweep"] = [p.to_dict() for p in self.com_sweep]
        return out


def check_layout(
    config: ThrusterConfig,
    *,
    length: float | None = None,
    com_axis: str | None = None,
    com_offsets: ArrayLike | None = None,
    scheduler: Any = None,
    progress: bool | None = None,
    chunk: int = FACET_CHUNK,
) -> CheckReport:
    """Controllability, failure tolerance, attainable set and error amplification.

    One pass over the facet table (``thrustalloc.facets.facet_sweep``) gives the
    inscribed ball, the ball after each single failure, positive span after every
    single and double failure and the balls of the centre-of-mass sweep.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    length : float, optional
        ``L`` for the inscribed ball, m (default: RMS torque arm).
    com_axis : {"x", "y", "z"}, optional
        Also sweep the centre of mass along this axis (:func:`com_sweep`).
    com_offsets : array_like, optional
        Offsets of the sweep, m (default ``linspace(-0.1, 0.1, 11)``).
    scheduler, progress
        Where the facet chunks run and whether to show progress
        (:func:`thrustalloc.parallel.map_chunks`).
    chunk : int
        5-column sets per chunk of the facet pass.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> report = ta.check_layout(config)
    >>> report.rank, report.positive_span, round(report.cdop, 4)
    (6, True, 4.1952)
    """
    L = resolve_length(config, length)
    shifts: list[FloatArray] = []
    if com_axis is not None:
        k = axis_index(com_axis)
        offs = checked_offsets(np.linspace(-0.1, 0.1, 11) if com_offsets is None else com_offsets)
        shifts = [np.eye(3)[k] * off for off in offs]
    sweep = facet_sweep(
        config,
        length=L,
        failures=True,
        spans=True,
        shifts=shifts,
        scheduler=scheduler,
        progress=progress,
        chunk=chunk,
    )
    rank = layout_rank(config)
    full = rank == 6 and config.n >= 6
    single_ball: dict[str, float] = {}
    if config.n > 1 and sweep.failed_depth is not None and sweep.failed_widest is not None:
        _, keep = survivors(config.n, 1)
        ranks = subset_rank(config, keep)
        for t in range(config.n):
            s = BallSummary(float(sweep.failed_depth[t]), None, float(sweep.failed_widest[t]))
            s.facets = int(np.isfinite(s.depth))
            ok = ranks[t] == 6 and config.n - 1 >= 6
            single_ball[config.names[t]] = ball_radius(s) if ok else 0.0
    return CheckReport(
        names=list(config.names),
        rank=rank,
        positive_span=sweep_positive_span(config, rank, sweep),
        cdop=cdop(config),
        pinv_frobenius=pinv_amplification(config),
        failures=tolerance_from_sweep(config, sweep),
        axes=axis_extremes(config),
        ball=ball_from_summary(sweep.ball, L) if full else InscribedBall(0.0, 0.0, L, 0.0, [], 0),
        single_failure_ball_radius=single_ball,
        com_sweep=None if com_axis is None else com_points(config, com_axis, shifts, sweep),
    )

"""How a layout's measures change as the centre of mass moves along one body axis."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.analysis.attainable import AXES, support_function
from thrustalloc.analysis.ball import ball_radius
from thrustalloc.analysis.tolerance import sweep_positive_span
from thrustalloc.config import MAX_ARM, ThrusterConfig
from thrustalloc.diagnostics import cdop, layout_rank, resolve_length
from thrustalloc.errors import OptionError
from thrustalloc.facets import FacetSweep, facet_sweep
from thrustalloc.numeric import real_array

__all__ = ["ComSweepPoint", "axis_index", "checked_offsets", "com_points", "com_sweep"]

FloatArray = NDArray[np.float64]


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
            "support": dict(zip(AXES, self.support, strict=True)),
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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> points = ta.com_sweep(config, "x", [0.0, 0.05])
    >>> [(p.offset, p.rank, p.positive_span) for p in points]
    [(0.0, 6, True), (0.05, 6, True)]
    """
    k = axis_index(axis)
    L = resolve_length(config, length)
    shifts = [np.eye(3)[k] * off for off in checked_offsets(offsets)]
    sweep = facet_sweep(
        config, length=L, spans=True, shifts=shifts, scheduler=scheduler, progress=progress
    )
    return com_points(config, axis, shifts, sweep)


def checked_offsets(offsets: Iterable[float] | ArrayLike) -> FloatArray:
    """Centre-of-mass offsets checked to be finite numbers, m, as a flat array.

    Parameters
    ----------
    offsets : array_like
        Displacements, m.

    Returns
    -------
    ndarray, shape (k,)

    Raises
    ------
    OptionError
        For no offsets or a value that is not a finite number.

    Examples
    --------
    >>> checked_offsets([[-0.1, 0.0], [0.1, 0.2]]).tolist()
    [-0.1, 0.0, 0.1, 0.2]
    """
    offs = real_array(offsets, "com offsets", OptionError).ravel()
    if offs.size and float(np.abs(offs).max()) > MAX_ARM:
        raise OptionError(
            f"com offsets: {float(np.abs(offs).max()):g} m is beyond {MAX_ARM:g} m (MAX_ARM); "
            "give offsets in m"
        )
    if offs.size == 0:
        raise OptionError(f"com offsets: expected finite numbers, found {offs.tolist()}")
    return offs


def com_points(
    config: ThrusterConfig,
    axis: str | int,
    shifts: list[FloatArray],
    sweep: FacetSweep,
) -> list[ComSweepPoint]:
    """The points of a centre-of-mass sweep from one facet sweep.

    Parameters
    ----------
    config : ThrusterConfig
        The unmoved layout.
    axis : {"x", "y", "z"} or {0, 1, 2}
        The axis of the sweep.
    shifts : list of ndarray (3,)
        The displacements, m, as given to the facet sweep.
    sweep : FacetSweep
        From ``facet_sweep`` with ``spans=True`` and these
        ``shifts`` (whose ``L`` the ball radii are in).

    Returns
    -------
    list of ComSweepPoint
        One per shift, in order.
    """
    k = axis_index(axis)
    spans = sweep_positive_span(config, layout_rank(config), sweep)
    eye = np.eye(6)
    dirs = np.stack([s * eye[j] for j in range(6) for s in (1.0, -1.0)])
    out = []
    for delta, ball in zip(shifts, sweep.shifted, strict=True):
        com = np.array(config.com, dtype=float) + delta
        moved = config.with_com(com)
        rank = layout_rank(moved)
        out.append(
            ComSweepPoint(
                axis="xyz"[k],
                offset=float(delta[k]),
                com=com.tolist(),
                rank=rank,
                positive_span=spans and rank == 6,
                cdop=cdop(moved),
                ball_radius=ball_radius(ball) if rank == 6 and config.n >= 6 else 0.0,
                support=support_function(moved, dirs).tolist(),
            )
        )
    return out


def axis_index(axis: str | int) -> int:
    """The index 0, 1 or 2 of a body axis given as ``"x"``/``"y"``/``"z"`` or an integer.

    Parameters
    ----------
    axis : str or int
        ``"x"``, ``"y"``, ``"z"`` (any case) or 0, 1, 2.

    Returns
    -------
    int

    Raises
    ------
    OptionError
        For anything else (booleans included).

    Examples
    --------
    >>> axis_index("Y"), axis_index(2)
    (1, 2)
    """
    if isinstance(axis, str) and axis.lower() in ("x", "y", "z"):
        return "xyz".index(axis.lower())
    if isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < 3:
        return int(axis)
    raise OptionError(f"axis {axis!r}: expected x, y or z")

"""Failure tolerance: which single and double thruster failures keep positive span."""

from __future__ import annotations

from dataclasses import dataclass
from math import comb
from typing import Any

from thrustalloc.config import ThrusterConfig
from thrustalloc.facets import FacetSweep, facet_sweep, failure_spans, survivors
from thrustalloc.spanning import MAX_HYPERPLANES, positive_span_lp

__all__ = ["FailureTolerance", "failure_tolerance", "sweep_positive_span", "tolerance_from_sweep"]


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
    (``thrustalloc.facets.failure_spans``) and one batched rank test. Past
    ``MAX_HYPERPLANES`` facets (more than 48 thrusters) one linear programme per
    failure set is faster, and is used instead.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> tolerance = ta.failure_tolerance(config)
    >>> len(tolerance.single_tolerated), len(tolerance.double_not_tolerated)
    (16, 24)
    """
    if comb(config.n, 5) > MAX_HYPERPLANES:
        return _tolerance_by_lp(config)
    sweep = facet_sweep(config, length=1.0, spans=True, scheduler=scheduler, progress=progress)
    return tolerance_from_sweep(config, sweep)


def _tolerance_by_lp(config: ThrusterConfig) -> FailureTolerance:
    names, n = config.names, config.n
    out: list[list[Any]] = []
    for failed in (1, 2):
        lost, keep = survivors(n, failed)
        ok = [positive_span_lp(config, k) for k in keep] if n - failed >= 1 else []
        label = [names[r[0]] if failed == 1 else (names[r[0]], names[r[1]]) for r in lost]
        # with no thruster left there is nothing to test: ``ok`` is empty, both lists too
        out += [
            [x for x, o in zip(label, ok, strict=False) if o],
            [x for x, o in zip(label, ok, strict=False) if not o],
        ]
    return FailureTolerance(*out)


def tolerance_from_sweep(config: ThrusterConfig, sweep: FacetSweep) -> FailureTolerance:
    """The :class:`FailureTolerance` of a layout from one facet sweep.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    sweep : FacetSweep
        From ``facet_sweep`` with ``spans=True``.

    Returns
    -------
    FailureTolerance
        Losing the only thruster of a one-thruster layout is not listed.
    """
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


def sweep_positive_span(config: ThrusterConfig, rank: int, sweep: FacetSweep) -> bool:
    """Positive span of the whole layout from a facet sweep.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    rank : int
        Its rank (:func:`~thrustalloc.diagnostics.layout_rank`).
    sweep : FacetSweep
        From ``facet_sweep`` with ``spans=True``.

    Returns
    -------
    bool
        Rank 6, at least 7 thrusters, and no facet with every thruster on one side.
    """
    return rank == 6 and config.n >= 7 and not sweep.one_sided

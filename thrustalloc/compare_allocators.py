"""Allocators side by side on the same demands: :func:`compare`.

Every allocator is built once for the layout and then called for each demand, as a
control loop would call it. Each call gives one :class:`CompareRecord`: status, thrusts,
fuel, lowest and highest thrust against the limits, the active thrusters and their
CDOP, the torque and force residuals and the solve time. Each allocator gets an
:class:`AllocatorSummary` over all demands (the result types live in
:mod:`thrustalloc.comparison`).

An allocator that cannot be built for the layout (its constructor raises an error of
this project, e.g. no usable thruster set once some have failed) does not stop the
comparison: each of its records has status ``failed``, no thrusts, and the error as its
message, and the error is also kept in the summary's ``notes``. Warnings raised while
building an allocator go to ``notes`` too. Mistakes that can be seen before building
anything (an unknown allocator, backend or option name, options for an allocator not
compared) raise at once.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocators.base import Allocator, get_allocator_class
from thrustalloc.allocators.failed import FailedAllocator
from thrustalloc.allocators.selection import allocator_names, options_for
from thrustalloc.comparison import AllocatorSummary, CompareRecord, Comparison
from thrustalloc.config import ThrusterConfig
from thrustalloc.demands import Demands
from thrustalloc.errors import ThrustAllocError
from thrustalloc.failures import FailedLayout, apply_failures

__all__ = ["AllocatorSummary", "CompareRecord", "Comparison", "compare"]

FloatArray = NDArray[np.float64]


def _build(
    name: str, layout: FailedLayout, opts: Mapping[str, Any]
) -> tuple[Allocator | None, list[str]]:
    """Build one allocator; return it (or None) and the notes raised while building."""
    notes: list[str] = []
    cls = get_allocator_class(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            inner = cls(layout.full, **opts)
        except (ThrustAllocError, np.linalg.LinAlgError) as exc:
            built: Allocator | None = None
            notes.append(f"could not be built: {exc}")
        else:  # failures are limits of the allocator built for the full layout
            built = FailedAllocator.from_full(layout, inner) if layout.any else inner
    notes[:0] = [f"warning: {w.message}" for w in caught]
    return built, notes


def _call(
    alloc: Allocator, demand: str, wrench: FloatArray, config: ThrusterConfig
) -> CompareRecord:
    try:
        return CompareRecord.from_allocation(demand, alloc.allocate(wrench))
    except ThrustAllocError as exc:
        return CompareRecord.failed(
            demand, alloc.name, alloc.backend, config, wrench, f"raised: {exc}"
        )


# ---------------------------------------------------------------------- compare
def compare(
    config: ThrusterConfig,
    demands: Demands | ArrayLike,
    allocators: Iterable[str] | str | None = None,
    backend: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | None = None,
) -> Comparison:
    """Run allocators side by side on the same demands.

    Parameters
    ----------
    config : ThrusterConfig
        The installed layout.
    demands : Demands or array_like, shape (k, 6) or (6,)
        Demanded wrenches ``[Tx, Ty, Tz, Fx, Fy, Fz]``; arrays are named
        ``demand1...``.
    allocators : iterable of str, optional
        Registered allocator names; default: every registered allocator.
    backend : str, optional
        Solver backend for every allocator that has a ``backend`` option (those that
        have none, such as ``pinv``, ignore it). A backend given in ``options`` for one
        allocator takes precedence.
    options : mapping of str to mapping, optional
        Per-allocator keyword options, e.g. ``{"pinv": {"subset_size": 7}}``.
    failed : iterable of str or int
        Thrusters failed off (see :func:`thrustalloc.failures.apply_failures`).
    stuck : mapping of str or int to float, optional
        Thrusters stuck on, with their thrust, N.

    Returns
    -------
    Comparison
        Records refer to the full layout even with failures: thrusts of all ``n``
        thrusters, stuck ones at their stuck thrust and failed-off ones at 0 N.

    Raises
    ------
    OptionError
        Unknown allocator (the message lists the registered ones), an allocator given
        twice, options for an allocator not compared, or an option name the allocator
        does not have (the message lists its options; also a ``TypeError``).
    BackendNotFound
        Unknown or missing backend (the message lists the known ones).
    ConfigError, OptionError
        Bad ``failed`` or ``stuck`` (see :func:`~thrustalloc.failures.apply_failures`).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> res = ta.compare(ta.load_config("paper16"), ta.load_demands("paper-table1"), "lp")
    >>> res.allocators, len(res.records), res.summary("lp").valid
    (('lp',), 5, 5)
    """
    if not isinstance(demands, Demands):
        demands = Demands.from_array(demands)
    names = allocator_names(allocators)
    opts = options_for(names, options, backend=backend, verb="compared")
    layout = apply_failures(config, failed, stuck)

    by_alloc: dict[str, list[CompareRecord]] = {}
    summaries = []
    for name in names:
        alloc, notes = _build(name, layout, opts[name])
        if alloc is None:
            be = str(opts[name].get("backend", ""))
            recs = [CompareRecord.failed(d, name, be, config, w, notes[-1]) for d, w in demands]
        else:
            be = alloc.backend
            recs = [_call(alloc, d, w, config) for d, w in demands]
        by_alloc[name] = recs
        summaries.append(AllocatorSummary.of(name, be, recs, notes))
    records = tuple(by_alloc[name][k] for k in range(len(demands)) for name in names)
    return Comparison(
        config=config,
        demands=demands,
        allocators=names,
        records=records,
        summaries=tuple(summaries),
        failures=layout,
    )

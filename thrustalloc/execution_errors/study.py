"""The execution-error study over allocators: :func:`monte_carlo` (the paper's Figure 1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.allocation import Allocation
from thrustalloc.allocators import Allocator
from thrustalloc.config import ThrusterConfig
from thrustalloc.execution_errors.inputs import as_demands, labelled_allocators
from thrustalloc.execution_errors.progress import ProgressLine
from thrustalloc.execution_errors.records import MonteCarloRecord
from thrustalloc.execution_errors.sampling import (
    Moments,
    check_model,
    check_samples,
    predicted_mean_square,
    simulate_errors,
)
from thrustalloc.files import Demands

__all__ = ["monte_carlo"]


def monte_carlo(
    config: ThrusterConfig,
    demands: Demands | ArrayLike,
    allocators: Sequence[str | Allocator] | None = None,
    *,
    error: str = "additive",
    sigma: float | None = None,
    angle: float | None = None,
    samples: int = 10_000,
    seed: int = 0,
    progress: bool = False,
) -> list[MonteCarloRecord]:
    """RMS allocation error under execution error, per allocator and demand, with its prediction.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    demands : Demands or array_like, shape (k, 6) or (6,)
        Demanded wrenches ``[Tx, Ty, Tz, Fx, Fy, Fz]``.
    allocators : sequence of str or Allocator, optional
        Registered names (built with their default options) or allocators already built
        for ``config``. Default: every registered allocator.
    error : {"additive", "proportional", "direction"}
        Error model (module docstring).
    sigma : float, optional
        Size of the additive (N) or proportional (relative) error. Default ``1e-3``.
    angle : float, optional
        Misalignment angle of the ``"direction"`` model, rad.
    samples : int
        Samples per allocator and demand.
    seed : int
        Seed of the random streams (see the module docstring).
    progress : bool
        Show a progress line on stderr.

    Returns
    -------
    list of MonteCarloRecord
        Allocators in the order given, demands within each.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> records = ta.monte_carlo(config, [[0, 0, 0, 0.01, 0, 0]], ["lp"], sigma=0.001,
    ...                          samples=200, seed=1)
    >>> r = records[0]
    >>> r.allocator, r.samples, r.rms_error > 0
    ('lp', 200, True)
    """
    if error != "direction" and sigma is None:
        sigma = 1e-3
    error, size = check_model(error, sigma, angle)
    samples = check_samples(samples)
    names, wrenches = as_demands(demands)
    built = labelled_allocators(config, allocators)
    bar = ProgressLine(len(built) * len(names), "montecarlo", progress)
    out = []
    for label, a in built:
        for k, (name, w) in enumerate(zip(names, wrenches, strict=True)):
            result = a.allocate(w)
            m = simulate_errors(
                config,
                result,
                error=error,
                size=size,
                samples=samples,
                rng=np.random.default_rng([seed, k]),
            )
            out.append(_record(config, label, name, result, m, error, size))
            bar.step(f"{label} {name}")
    return out


def _record(
    config: ThrusterConfig,
    label: str,
    demand: str,
    result: Allocation,
    m: Moments,
    error: str,
    size: float,
) -> MonteCarloRecord:
    rms = float(np.sqrt(m.mean))
    se = float(np.sqrt(m.var / m.n) / (2 * rms)) if rms > 0 else 0.0
    return MonteCarloRecord(
        allocator=label,
        demand=demand,
        status=str(result.status),
        active=len(result.active),
        cdop=float(result.cdop),
        rms_error=rms,
        predicted_rms=float(
            np.sqrt(predicted_mean_square(config, result, error=error, size=size))
        ),
        rms_se=se,
        rms_torque=float(np.sqrt(m.torque / m.n)),
        rms_force=float(np.sqrt(m.force / m.n)),
        bias=float(np.linalg.norm(result.residual)),
        samples=m.n,
        error=error,
        sigma=size,
    )

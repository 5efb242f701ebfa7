"""The execution-error study over thruster subsets grouped by CDOP (the paper's Table 2)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocators import allocator
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError
from thrustalloc.execution_errors.inputs import as_demands
from thrustalloc.execution_errors.progress import ProgressLine
from thrustalloc.execution_errors.records import SubsetGroupRecord
from thrustalloc.execution_errors.sampling import (
    check_model,
    check_samples,
    predicted_mean_square,
    simulate_errors,
)
from thrustalloc.files import Demands
from thrustalloc.study_groups import SampledGroup, sampled_groups

__all__ = ["subset_study"]

FloatArray = NDArray[np.float64]


def subset_study(
    config: ThrusterConfig,
    demands: Demands | ArrayLike,
    sizes: Sequence[int] = (7, 8, 9),
    *,
    error: str = "additive",
    sigma: float | None = None,
    angle: float | None = None,
    samples: int = 2_000,
    subsets_per_group: int = 20,
    seed: int = 0,
    progress: bool = False,
    scheduler: Any = None,
) -> list[SubsetGroupRecord]:
    """The paper's Table 2: pseudo-inverse over subsets grouped by size and CDOP.

    For each size, the rank-6 subsets are grouped by CDOP (as ``thrustalloc cdop``);
    up to ``subsets_per_group`` of each group are drawn at random (seeded), each is
    used by ``pinv`` with ``subset=`` on every demand, and ``samples`` execution errors
    per subset are simulated (vectorised).

    Parameters
    ----------
    config, demands, error, sigma, angle, seed, progress
        As in :func:`~thrustalloc.execution_errors.monte_carlo`.
    sizes : sequence of int
        Subset sizes (the paper: 7, 8, 9).
    samples : int
        Samples per subset and demand.
    subsets_per_group : int
        Subsets simulated per group (all of them when the group is smaller).
    scheduler : optional
        Where the subset enumeration runs (:func:`thrustalloc.parallel.map_chunks`). The
        groups are found in chunks, holding only their distinct CDOP values
        (``thrustalloc.study_groups``), not every subset.

    Returns
    -------
    list of SubsetGroupRecord
        By size, then CDOP, then demand.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> rows = ta.subset_study(config, [[0, 0, 0, 0.01, 0, 0]], sizes=(7,), samples=50,
    ...                        subsets_per_group=2)
    >>> sorted({(r.size, r.sampled) for r in rows})
    [(7, 2)]
    """
    if error != "direction" and sigma is None:
        sigma = 1e-3
    error, size_ = check_model(error, sigma, angle)
    samples = check_samples(samples)
    if isinstance(subsets_per_group, bool) or int(subsets_per_group) < 1:
        raise OptionError(f"subsets_per_group: must be >= 1, found {subsets_per_group!r}")
    names, wrenches = as_demands(demands)
    chooser = np.random.default_rng([seed, 2**31])
    groups = sampled_groups(
        config,
        [int(s) for s in sizes],
        int(subsets_per_group),
        chooser,
        scheduler=scheduler,
        progress=progress if progress else False,
    )
    bar = ProgressLine(sum(len(g.chosen) for g in groups), "table2", progress)
    run = _Run(config, wrenches, error, size_, samples, seed)
    out = []
    for g, group in enumerate(groups):
        sums = run.group(g, group, bar)
        out += [
            sums[d].record(group, name, error=error, sigma=size_, samples=samples)
            for d, name in enumerate(names)
        ]
    return out


@dataclass
class _Sums:
    """One group's results on one demand, over its sampled subsets."""

    mean: list[float] = field(default_factory=list)
    var: list[float] = field(default_factory=list)
    pred: list[float] = field(default_factory=list)
    cdop: list[float] = field(default_factory=list)
    ool: int = 0

    def record(
        self, group: SampledGroup, demand: str, *, error: str, sigma: float, samples: int
    ) -> SubsetGroupRecord:
        """The pooled record of the group on this demand."""
        ms = float(np.mean(self.mean))
        rms = float(np.sqrt(ms))
        se_ms = float(np.sqrt(np.sum(self.var) / samples) / len(group.chosen))
        return SubsetGroupRecord(
            size=group.size,
            cdop=group.cdop,
            subsets=group.subsets,
            controllable=group.controllable,
            sampled=len(group.chosen),
            demand=demand,
            rms_error=rms,
            predicted_rms=float(np.sqrt(np.mean(self.pred))),
            rms_se=se_ms / (2 * rms) if rms > 0 else 0.0,
            active_cdop=float(np.sqrt(np.mean(self.cdop))),
            out_of_limits=int(self.ool),
            samples=samples,
            error=error,
            sigma=sigma,
        )


@dataclass(frozen=True, eq=False)
class _Run:
    """What every group of one study is simulated with."""

    config: ThrusterConfig
    wrenches: FloatArray
    error: str
    size: float
    samples: int
    seed: int

    def group(self, g: int, group: SampledGroup, bar: ProgressLine) -> list[_Sums]:
        """Simulate the sampled subsets of group ``g`` on every demand."""
        config, error, size = self.config, self.error, self.size
        sums = [_Sums() for _ in self.wrenches]
        for j, s in enumerate(group.chosen):
            a = allocator("pinv", config, subset=s.tolist())
            for d, w in enumerate(self.wrenches):
                result = a.allocate(w)
                rng = np.random.default_rng([self.seed, g, j, d])
                m = simulate_errors(
                    config, result, error=error, size=size, samples=self.samples, rng=rng
                )
                acc = sums[d]
                acc.mean.append(m.mean)
                acc.var.append(m.var)
                acc.pred.append(predicted_mean_square(config, result, error=error, size=size))
                acc.cdop.append(result.cdop**2)
                acc.ool += str(result.status) == "out_of_limits"
            bar.step(f"size {group.size} CDOP {group.cdop:.4f}")
        return sums

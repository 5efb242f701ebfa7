"""What the execution-error studies return: one record per run, ready for JSON and CSV."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["MonteCarloRecord", "SubsetGroupRecord"]


@dataclass(frozen=True)
class MonteCarloRecord:
    """One allocator on one demand under one error model.

    Attributes
    ----------
    allocator : str
        Allocator name (with options when not the defaults, e.g. ``pinv(subset_size=8)``).
    demand : str
        Demand name.
    status : str
        The allocation's status (``out_of_limits`` answers are simulated too).
    active : int
        Number of thrusters taking part.
    cdop : float
        CDOP of those thrusters.
    rms_error : float
        Monte Carlo RMS of ``|E|`` (N·m and N in one norm, as CDOP).
    predicted_rms : float
        Analytic RMS of ``|E|`` (see the module docstring).
    rms_se : float
        Standard error of ``rms_error`` (from the sample variance of ``|E|^2``).
    rms_torque, rms_force : float
        Monte Carlo RMS of the torque part (N·m) and force part (N) of ``E``.
    bias : float
        ``|C - D F|``, the error without execution error.
    samples : int
    error : str
        Error model.
    sigma : float
        Its size (N, relative, or rad).
    """

    allocator: str
    demand: str
    status: str
    active: int
    cdop: float
    rms_error: float
    predicted_rms: float
    rms_se: float
    rms_torque: float
    rms_force: float
    bias: float
    samples: int
    error: str
    sigma: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (for JSON and CSV)."""
        return asdict(self)


@dataclass(frozen=True)
class SubsetGroupRecord:
    """Pseudo-inverse over the rank-6 subsets of one size sharing one CDOP, one demand.

    Attributes
    ----------
    size, cdop : int, float
        The group (a column of the paper's Table 2).
    subsets : int
        Rank-6 subsets in the group.
    controllable : int
        Of those, how many positively span R^6.
    sampled : int
        Subsets of the group simulated (chosen at random, seeded).
    demand : str
    rms_error, predicted_rms, rms_se : float
        As in :class:`MonteCarloRecord`, pooled over the sampled subsets.
    active_cdop : float
        RMS over the sampled subsets of the CDOP of the thrusters taking part (equal to
        ``cdop`` unless the pseudo-inverse leaves a subset member at zero thrust).
    out_of_limits : int
        Sampled subsets whose pseudo-inverse thrusts break a limit for this demand.
    samples : int
        Samples per subset.
    error : str
    sigma : float
    """

    size: int
    cdop: float
    subsets: int
    controllable: int
    sampled: int
    demand: str
    rms_error: float
    predicted_rms: float
    rms_se: float
    active_cdop: float
    out_of_limits: int
    samples: int
    error: str
    sigma: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (for JSON and CSV)."""
        return asdict(self)

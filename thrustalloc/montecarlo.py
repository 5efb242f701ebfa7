r"""Execution-error study (Yue & Duan 2011, section 3): how thrust errors become wrench errors.

Each allocator turns a demanded wrench ``C`` into thrusts ``F``; the thrusters then
execute ``F + dF`` (or thrust along slightly wrong directions) and the spacecraft gets
``D (F + dF)``. The allocation error is

.. math:: E = C - D (F + dF) = (C - D F) - D\,dF .

The study draws many ``dF`` at once (vectorised over samples), reports the RMS of
``|E|`` beside its analytic value and the CDOP of the thrusters that take part, and
repeats this over allocators (:func:`monte_carlo`) or over thruster subsets for the
pseudo-inverse (:func:`subset_study`, the paper's Table 2).

Error models (``error=``)
-------------------------
``"additive"``
    ``dF_i ~ N(0, sigma^2)`` (N) on the *active* thrusters only, those with
    ``|F_i| > ACTIVE_RTOL * f_max_i`` (:attr:`Allocation.active`): a thruster that is
    not fired makes no error, and the paper's CDOP counts the thrusters taking part.
    Prediction: :math:`\mathrm{E}|E|^2 = |C - DF|^2 + \sigma^2\,\mathrm{CDOP}^2`.
``"proportional"``
    ``dF_i = F_i * eps_i``, ``eps_i ~ N(0, sigma^2)`` (``sigma`` relative, e.g. 0.01 for
    1 %). Prediction: :math:`|C - DF|^2 + \sigma^2 \sum_i F_i^2 \lVert h_i \rVert^2`.
``"direction"``
    Each thrust direction is tilted by exactly ``angle`` (rad) towards a uniformly
    random azimuth around it (a misalignment cone); magnitudes are exact. With
    :math:`M_i = [[r_i]_\times; I]`, :math:`r_i = d_i - c`, the prediction is
    :math:`|C - DF - (\cos\theta - 1) DF|^2 + \tfrac{\sin^2\theta}{2} \sum_i F_i^2
    (2|r_i|^2 + 3 - \lVert h_i \rVert^2)`.

Errors are not clipped to the thrust limits: the model is the paper's linear one. The
pseudo-inverse's ``out_of_limits`` answers are simulated as the paper does and keep
their status in the records.

Reproducibility: every run of one demand (index ``k``) draws from
``numpy.random.default_rng([seed, k])``, so each allocator sees the same random stream
for a demand, and results do not depend on which allocators are listed.
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, TextIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation
from thrustalloc.allocators import Allocator, allocator, available_allocators
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import (
    column_norms_sq,
)
from thrustalloc.errors import DemandError, OptionError
from thrustalloc.files import Demands
from thrustalloc.study_groups import sampled_groups

__all__ = [
    "ERROR_MODELS",
    "MonteCarloRecord",
    "SubsetGroupRecord",
    "monte_carlo",
    "predicted_mean_square",
    "sample_errors",
    "subset_study",
]

FloatArray = NDArray[np.float64]

#: Names accepted by ``error=``.
ERROR_MODELS = ("additive", "proportional", "direction")

#: Samples drawn per vectorised batch (bounds memory: batch x n x 3 floats).
SAMPLE_BATCH = 50_000


# --------------------------------------------------------------------------- records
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


# --------------------------------------------------------------------------- progress
class _Progress:
    """A one-line progress indicator on stderr (no dependency)."""

    def __init__(self, total: int, label: str, enabled: bool, stream: TextIO | None = None):
        self.total, self.label, self.enabled = total, label, enabled and total > 0
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0

    def step(self, what: str = "") -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 24
        filled = int(width * self.done / self.total)
        bar = "#" * filled + "." * (width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {what[:40]:<40}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


# --------------------------------------------------------------------------- core
def _check_model(error: str, sigma: float | None, angle: float | None) -> tuple[str, float]:
    if error not in ERROR_MODELS:
        raise OptionError(f"error model {error!r}: expected one of {', '.join(ERROR_MODELS)}")
    if error == "direction":
        if angle is None or sigma is not None:
            raise OptionError("error model 'direction': give angle (rad), not sigma")
        size = angle
    else:
        if sigma is None or angle is not None:
            raise OptionError(f"error model {error!r}: give sigma, not angle")
        size = sigma
    size_f = float(size)
    if not np.isfinite(size_f) or size_f < 0:
        what = "angle" if error == "direction" else "sigma"
        raise OptionError(f"{what}: must be a finite number >= 0, found {size!r}")
    return error, size_f


def _check_samples(samples: int) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise OptionError(f"samples: must be an integer >= 2, found {samples!r}")
    return int(samples)


def sample_errors(
    config: ThrusterConfig,
    thrusts: ArrayLike,
    active: Sequence[int],
    *,
    error: str,
    size: float,
    samples: int,
    rng: np.random.Generator,
) -> FloatArray:
    """Wrench errors ``D F - D' (F + dF)`` of one thrust vector, shape (samples, 6).

    Vectorised over the samples; ``size`` is ``sigma`` (N or relative) or the angle
    (rad) of the error model. Add ``C - D F`` to get the allocation error ``E``.
    """
    F = np.asarray(thrusts, dtype=float)
    mask = np.zeros(config.n, dtype=bool)
    mask[list(active)] = True
    if error == "additive":
        dF = size * rng.standard_normal((samples, config.n)) * mask
        return -dF @ config.D.T
    if error == "proportional":
        dF = size * rng.standard_normal((samples, config.n)) * (F * mask)
        return -dF @ config.D.T
    # direction: tilt e_i by `size` towards azimuth phi around it
    e = config.directions
    p = np.cross(e, np.eye(3)[np.argmin(np.abs(e), axis=1)])
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    q = np.cross(e, p)
    phi = rng.uniform(0.0, 2 * np.pi, size=(samples, config.n))
    delta = (np.cos(size) - 1.0) * e + np.sin(size) * (
        np.cos(phi)[..., None] * p + np.sin(phi)[..., None] * q
    )  # (samples, n, 3)
    r = config.positions - config.com
    w = (F * mask)[None, :, None]
    torque = (np.cross(r, delta) * w).sum(axis=1)
    force = (delta * w).sum(axis=1)
    return -np.hstack([torque, force])


def predicted_mean_square(
    config: ThrusterConfig, result: Allocation, *, error: str, size: float
) -> float:
    """Analytic ``E|E|^2`` of one allocation under an error model (module docstring)."""
    bias = -np.asarray(result.residual)  # C - D F
    F = np.zeros(config.n)
    idx = list(result.active)
    F[idx] = result.thrusts[idx]
    hsq = column_norms_sq(config)
    if error == "additive":
        return float(bias @ bias + size**2 * hsq[idx].sum())
    if error == "proportional":
        return float(bias @ bias + size**2 * (F**2 * hsq).sum())
    r = config.positions - config.com
    mean = bias - (np.cos(size) - 1.0) * (config.D @ F)
    spread = 0.5 * np.sin(size) ** 2 * (F**2 * (2 * (r**2).sum(axis=1) + 3 - hsq)).sum()
    return float(mean @ mean + spread)


@dataclass
class _Moments:
    """Running sums of |E|^2 and its square, and of the torque/force parts."""

    n: int = 0
    s1: float = 0.0
    s2: float = 0.0
    torque: float = 0.0
    force: float = 0.0

    def add(self, E: FloatArray) -> None:
        sq = np.einsum("ij,ij->i", E, E)
        self.n += len(sq)
        self.s1 += float(sq.sum())
        self.s2 += float((sq**2).sum())
        self.torque += float((E[:, :3] ** 2).sum())
        self.force += float((E[:, 3:] ** 2).sum())

    @property
    def mean(self) -> float:
        return self.s1 / self.n

    @property
    def var(self) -> float:
        return max(self.s2 / self.n - self.mean**2, 0.0) * self.n / (self.n - 1)


def _simulate(
    config: ThrusterConfig,
    result: Allocation,
    *,
    error: str,
    size: float,
    samples: int,
    rng: np.random.Generator,
) -> _Moments:
    bias = -np.asarray(result.residual)
    m = _Moments()
    for start in range(0, samples, SAMPLE_BATCH):
        k = min(SAMPLE_BATCH, samples - start)
        E = bias + sample_errors(
            config, result.thrusts, result.active, error=error, size=size, samples=k, rng=rng
        )
        m.add(E)
    return m


def _as_demands(demands: Demands | ArrayLike) -> tuple[list[str], FloatArray]:
    if isinstance(demands, Demands):
        return list(demands.names), np.asarray(demands.wrenches, dtype=float)
    w = np.asarray(demands, dtype=float)
    if w.ndim == 1:
        w = w[None, :]
    if w.ndim != 2 or w.shape[1] != 6 or w.shape[0] == 0:
        raise DemandError(f"demands: expected shape (k, 6) or (6,), found {w.shape}")
    return [f"demand{i + 1}" for i in range(len(w))], w


def _label(a: Allocator) -> str:
    """The allocator's name, with the options that differ from their defaults."""
    params = inspect.signature(type(a).__init__).parameters
    changed = {
        k: v
        for k, v in a.options.items()
        if k in params and not _same(params[k].default, v) and not _empty(v)
    }
    if not changed:
        return a.name
    return f"{a.name}({', '.join(f'{k}={v!r}' for k, v in changed.items())})"


def _empty(value: Any) -> bool:
    return value is None or (
        hasattr(value, "__len__") and not isinstance(value, str) and len(value) == 0
    )


def _same(default: Any, value: Any) -> bool:
    try:
        return bool(default is value or default == value)
    except (TypeError, ValueError):  # e.g. arrays
        return False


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
    """
    if error != "direction" and sigma is None:
        sigma = 1e-3
    error, size = _check_model(error, sigma, angle)
    samples = _check_samples(samples)
    names, wrenches = _as_demands(demands)
    built: list[tuple[str, Allocator]] = []
    for a in available_allocators() if allocators is None else allocators:
        if isinstance(a, Allocator):
            if a.config is not config:
                raise OptionError(f"allocator {a!r}: built for another layout")
            built.append((_label(a), a))
        else:
            built.append((a, allocator(a, config)))
    bar = _Progress(len(built) * len(names), "montecarlo", progress)
    out = []
    for label, a in built:
        for k, (name, w) in enumerate(zip(names, wrenches)):
            result = a.allocate(w)
            m = _simulate(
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
    m: _Moments,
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


# --------------------------------------------------------------------------- Table 2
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
        As in :func:`monte_carlo`.
    sizes : sequence of int
        Subset sizes (the paper: 7, 8, 9).
    samples : int
        Samples per subset and demand.
    subsets_per_group : int
        Subsets simulated per group (all of them when the group is smaller).
    scheduler : optional
        Where the subset enumeration runs (:func:`thrustalloc.parallel.map_chunks`). The
        groups are found in chunks, holding only their distinct CDOP values
        (:mod:`thrustalloc.study_groups`), not every subset.

    Returns
    -------
    list of SubsetGroupRecord
        By size, then CDOP, then demand.
    """
    if error != "direction" and sigma is None:
        sigma = 1e-3
    error, size_ = _check_model(error, sigma, angle)
    samples = _check_samples(samples)
    if isinstance(subsets_per_group, bool) or int(subsets_per_group) < 1:
        raise OptionError(f"subsets_per_group: must be >= 1, found {subsets_per_group!r}")
    names, wrenches = _as_demands(demands)
    chooser = np.random.default_rng([seed, 2**31])
    picked = [
        (g.size, g.cdop, g.subsets, g.controllable, g.chosen)
        for g in sampled_groups(
            config,
            [int(s) for s in sizes],
            int(subsets_per_group),
            chooser,
            scheduler=scheduler,
            progress=progress if progress else False,
        )
    ]
    bar = _Progress(sum(len(p[4]) for p in picked), "table2", progress)
    out = []
    for g, (k, value, total, controllable, chosen) in enumerate(picked):
        per_demand = [{"mean": [], "var": [], "pred": [], "cdop": [], "ool": 0} for _ in names]
        for j, s in enumerate(chosen):
            a = allocator("pinv", config, subset=s.tolist())
            for d, w in enumerate(wrenches):
                result = a.allocate(w)
                rng = np.random.default_rng([seed, g, j, d])
                m = _simulate(config, result, error=error, size=size_, samples=samples, rng=rng)
                acc = per_demand[d]
                acc["mean"].append(m.mean)
                acc["var"].append(m.var)
                acc["pred"].append(predicted_mean_square(config, result, error=error, size=size_))
                acc["cdop"].append(result.cdop**2)
                acc["ool"] += str(result.status) == "out_of_limits"
            bar.step(f"size {k} CDOP {value:.4f}")
        for d, name in enumerate(names):
            acc = per_demand[d]
            ms = float(np.mean(acc["mean"]))
            rms = float(np.sqrt(ms))
            se_ms = float(np.sqrt(np.sum(acc["var"]) / samples) / len(chosen))
            out.append(
                SubsetGroupRecord(
                    size=k,
                    cdop=value,
                    subsets=total,
                    controllable=controllable,
                    sampled=len(chosen),
                    demand=name,
                    rms_error=rms,
                    predicted_rms=float(np.sqrt(np.mean(acc["pred"]))),
                    rms_se=se_ms / (2 * rms) if rms > 0 else 0.0,
                    active_cdop=float(np.sqrt(np.mean(acc["cdop"]))),
                    out_of_limits=int(acc["ool"]),
                    samples=samples,
                    error=error,
                    sigma=size_,
                )
            )
    return out

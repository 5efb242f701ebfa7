"""Execution errors: the error models, their samples and their analytic mean square.

See :mod:`thrustalloc.execution_errors` for the models. :func:`sample_errors` draws many
wrench errors of one thrust vector at once, :func:`predicted_mean_square` gives their
analytic mean square, and :func:`simulate_errors` accumulates the moments of the
allocation error over any number of samples in batches of :data:`SAMPLE_BATCH`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import column_norms_sq
from thrustalloc.errors import OptionError
from thrustalloc.numeric import number

__all__ = [
    "ERROR_MODELS",
    "SAMPLE_BATCH",
    "Moments",
    "check_model",
    "check_samples",
    "predicted_mean_square",
    "sample_errors",
    "simulate_errors",
]

FloatArray = NDArray[np.float64]

#: Names accepted by ``error=``.
ERROR_MODELS = ("additive", "proportional", "direction")

#: Samples drawn per vectorised batch (bounds memory: batch x n x 3 floats).
SAMPLE_BATCH = 50_000


def check_model(error: str, sigma: float | None, angle: float | None) -> tuple[str, float]:
    """An error model's name and size, checked.

    Parameters
    ----------
    error : str
        One of :data:`ERROR_MODELS`.
    sigma : float or None
        Size of the ``"additive"`` (N) or ``"proportional"`` (relative) model.
    angle : float or None
        Angle of the ``"direction"`` model, rad.

    Returns
    -------
    error : str
    size : float
        ``sigma`` or ``angle``, whichever the model takes.

    Raises
    ------
    OptionError
        For an unknown model, the wrong one of ``sigma`` and ``angle``, or a size that
        is not a finite number >= 0.

    Examples
    --------
    >>> check_model("direction", None, 0.01)
    ('direction', 0.01)
    """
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
    what = "angle" if error == "direction" else "sigma"
    size_f = number(size, what, OptionError)
    if size_f < 0:
        raise OptionError(f"{what}: must be a finite number >= 0, found {size!r}")
    return error, size_f


def check_samples(samples: int) -> int:
    """A number of samples checked to be an integer >= 2.

    Parameters
    ----------
    samples : int

    Returns
    -------
    int

    Raises
    ------
    OptionError
        For a boolean, a non-integer or a number below 2.
    """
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
class Moments:
    """Running sums of ``|E|^2`` and its square, and of the torque and force parts.

    Attributes
    ----------
    n : int
        Samples added.
    s1, s2 : float
        Sums of ``|E|^2`` and of ``|E|^4``.
    torque, force : float
        Sums of the squared torque (N·m) and force (N) parts of ``E``.
    """

    n: int = 0
    s1: float = 0.0
    s2: float = 0.0
    torque: float = 0.0
    force: float = 0.0

    def add(self, E: FloatArray) -> None:
        """Add samples ``E``, shape (k, 6)."""
        sq = np.einsum("ij,ij->i", E, E)
        self.n += len(sq)
        self.s1 += float(sq.sum())
        self.s2 += float((sq**2).sum())
        self.torque += float((E[:, :3] ** 2).sum())
        self.force += float((E[:, 3:] ** 2).sum())

    @property
    def mean(self) -> float:
        """Mean of ``|E|^2``."""
        return self.s1 / self.n

    @property
    def var(self) -> float:
        """Sample variance of ``|E|^2``."""
        return max(self.s2 / self.n - self.mean**2, 0.0) * self.n / (self.n - 1)


def simulate_errors(
    config: ThrusterConfig,
    result: Allocation,
    *,
    error: str,
    size: float,
    samples: int,
    rng: np.random.Generator,
) -> Moments:
    """Moments of the allocation error ``E`` of one allocation over ``samples`` draws.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    result : Allocation
        The allocation whose thrusts are executed with errors.
    error, size
        The error model and its size (:func:`check_model`).
    samples : int
        Draws, taken in batches of :data:`SAMPLE_BATCH`.
    rng : numpy.random.Generator
        The random stream.

    Returns
    -------
    Moments
    """
    bias = -np.asarray(result.residual)
    m = Moments()
    for start in range(0, samples, SAMPLE_BATCH):
        k = min(SAMPLE_BATCH, samples - start)
        E = bias + sample_errors(
            config, result.thrusts, result.active, error=error, size=size, samples=k, rng=rng
        )
        m.add(E)
    return m

r"""Sensor noise: what the controller sees instead of the true state.

Each measurement is the true value plus zero-mean Gaussian white noise, drawn anew at
every control step from a seeded generator:

- attitude: :math:`q_m = q \otimes \delta q(\theta)`, a rotation by the small body-frame
  vector :math:`\theta \sim N(0, \sigma_q^2 I)`, rad (the error of a star tracker);
- rate: :math:`\omega_m = \omega + N(0, \sigma_\omega^2 I)`, rad/s (a gyro);
- position and velocity: :math:`r_m = r + N(0, \sigma_r^2 I)`,
  :math:`v_m = v + N(0, \sigma_v^2 I)`, m and m/s, in the frame of the position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thrustalloc.errors import ConfigError
from thrustalloc.sim.attitude import quat_from_axis_angle, quat_mul
from thrustalloc.sim.body import State
from thrustalloc.sim.plant.thruster_errors import non_negative

__all__ = ["NoisySensors", "SensorNoise"]


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the measurement noise, per axis (module docstring).

    Attributes
    ----------
    attitude : float
        rad (default 0); 1e-4 rad is about 20 arcsec.
    rate : float
        rad/s (default 0).
    position : float
        m (default 0).
    velocity : float
        m/s (default 0).
    seed : int
        Seed of the random stream (default 0).

    Raises
    ------
    ConfigError
        A value that is not a finite number >= 0, or a seed that is not an integer >= 0.

    Examples
    --------
    >>> s = State(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    >>> m = SensorNoise(position=0.01, seed=3).sensors().measure(s)
    >>> np.round(m.position, 4), m.attitude  # noisy position, exact attitude
    (array([ 0.0204, -0.0256,  0.0042]), array([1., 0., 0., 0.]))
    """

    attitude: float = 0.0
    rate: float = 0.0
    position: float = 0.0
    velocity: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        units = {"attitude": "rad", "rate": "rad/s", "position": "m", "velocity": "m/s"}
        for name, unit in units.items():
            value = non_negative(getattr(self, name), f"sensor noise {name}", unit)
            object.__setattr__(self, name, value)
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ConfigError(f"sensor noise seed: expected an integer >= 0, found {s!r}")

    def sensors(self, seed: object = None) -> NoisySensors:
        """Sensors with this noise; ``seed`` overrides :attr:`seed` (e.g. ``[seed, run]``)."""
        return NoisySensors(self, self.seed if seed is None else seed)


class NoisySensors:
    """Measures states with a :class:`SensorNoise`, drawing from its own generator.

    Parameters
    ----------
    noise : SensorNoise
    seed : optional
        Seed of the generator (``numpy.random.default_rng``).
    """

    def __init__(self, noise: SensorNoise, seed: object = 0) -> None:
        self.noise = noise
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Start the random stream again from its seed."""
        self.rng = np.random.default_rng(self._seed)

    def measure(self, state: State) -> State:
        """A noisy copy of ``state``; the noise of each quantity is drawn only when > 0.

        The draws come in the order attitude, rate, position, velocity, three numbers each.
        """
        nz = self.noise
        q = state.attitude
        if nz.attitude > 0.0:
            theta = nz.attitude * self.rng.standard_normal(3)
            angle = float(np.linalg.norm(theta))
            if angle > 0.0:
                q = quat_mul(q, quat_from_axis_angle(theta, angle))
        rate = state.rate + nz.rate * self.rng.standard_normal(3) if nz.rate > 0 else state.rate
        pos = (
            state.position + nz.position * self.rng.standard_normal(3)
            if nz.position > 0
            else state.position
        )
        vel = (
            state.velocity + nz.velocity * self.rng.standard_normal(3)
            if nz.velocity > 0
            else state.velocity
        )
        return State(pos.copy(), vel.copy(), np.array(q, dtype=float), rate.copy())

"""Controllers: PD attitude and translation, or any callable ``(state, t) -> wrench``.

A controller returns the body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N) it
asks the allocator for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import ConfigError
from thrustalloc.sim.body import RigidBody, State, quat_conj, quat_mul, quat_to_matrix

__all__ = ["Gains", "PDController"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Gains:
    """PD gains as closed-loop bandwidth and damping ratio of each loop.

    The defaults give a well-damped 90° slew with a 5 m translation of the default
    50 kg body on paper16 (0.04 N thrusters) in about 200 s (attitude) and 400 s
    (position), with the demand mostly inside what the thrusters can give.

    Attributes
    ----------
    attitude_bandwidth : float
        Natural frequency of the attitude loop, rad/s (default 0.05).
    attitude_damping : float
        Its damping ratio (default 0.9).
    position_bandwidth : float
        Natural frequency of the translation loop, rad/s (default 0.015).
    position_damping : float
        Its damping ratio (default 0.9).
    """

    attitude_bandwidth: float = 0.05
    attitude_damping: float = 0.9
    position_bandwidth: float = 0.015
    position_damping: float = 0.9

    def __post_init__(self) -> None:
        for name in (
            "attitude_bandwidth",
            "attitude_damping",
            "position_bandwidth",
            "position_damping",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v < math.inf):
                raise ConfigError(f"{name}: expected a finite number >= 0, found {v!r}")
            object.__setattr__(self, name, float(v))


class PDController:
    r"""PD control of attitude (quaternion error) and position.

    .. math::

        \tau_B = -J \left(\omega_a^2 \, 2\,\mathrm{sgn}(q_{e,w})\, q_{e,v}
                 + 2 \zeta_a \omega_a \, \omega\right), \qquad
        q_e = q_t^{*} \otimes q

        f_I = -m \left(\omega_p^2 (r - r_t) + 2 \zeta_p \omega_p \, v\right), \qquad
        f_B = R(q)^T f_I

    so that each small-error loop is a second-order system with the bandwidth
    :math:`\omega` and damping :math:`\zeta` of :class:`Gains`; the sign of
    :math:`q_{e,w}` takes the shorter way round.

    Parameters
    ----------
    body : RigidBody
        Mass and inertia the controller assumes.
    target_attitude : array_like, shape (4,)
        Unit quaternion ``[w, x, y, z]`` (body to inertial) to reach.
    target_position : array_like, shape (3,)
        Inertial position to reach, m.
    gains : Gains, optional
        Default :class:`Gains`.
    """

    def __init__(
        self,
        body: RigidBody,
        target_attitude: ArrayLike,
        target_position: ArrayLike,
        gains: Gains | None = None,
    ) -> None:
        self.gains = gains or Gains()
        self.body = body
        self.target_attitude = np.asarray(target_attitude, dtype=float)
        self.target_position = np.asarray(target_position, dtype=float)
        g = self.gains
        self._kpa = g.attitude_bandwidth**2
        self._kda = 2 * g.attitude_damping * g.attitude_bandwidth
        self._kpp = body.mass * g.position_bandwidth**2
        self._kdp = body.mass * 2 * g.position_damping * g.position_bandwidth
        self._qt_conj = quat_conj(self.target_attitude)

    def __call__(self, state: State, t: float) -> FloatArray:
        """Body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` for ``state`` at time ``t``."""
        qe = quat_mul(self._qt_conj, state.attitude)
        sign = 1.0 if qe[0] >= 0 else -1.0
        torque = -self.body.inertia @ (self._kpa * 2 * sign * qe[1:] + self._kda * state.rate)
        f_inertial = -self._kpp * (state.position - self.target_position) - (
            self._kdp * state.velocity
        )
        f_body = quat_to_matrix(state.attitude).T @ f_inertial
        return np.concatenate([torque, f_body])

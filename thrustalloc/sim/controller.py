"""Controllers: PD or PID attitude and translation, or any callable ``(state, t) -> wrench``.

A controller returns the body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N) it
asks the allocator for. :class:`PDController` is the plain loop; :class:`PIDController`
adds an integral term (:class:`Integral`), a feed-forward term and the Hill frame of an
orbit for the translation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import ConfigError
from thrustalloc.numeric import number
from thrustalloc.sim.attitude import quat_conj, quat_mul, quat_to_matrix
from thrustalloc.sim.body import RigidBody, State

__all__ = ["Gains", "Integral", "PDController", "PIDController"]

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

    Examples
    --------
    >>> from thrustalloc.sim import Gains
    >>> Gains(attitude_bandwidth=0.1).attitude_bandwidth, Gains().position_damping
    (0.1, 0.9)
    """

    attitude_bandwidth: float = 0.05
    attitude_damping: float = 0.9
    position_bandwidth: float = 0.015
    position_damping: float = 0.9

    def __post_init__(self) -> None:
        _non_negative(
            self,
            ("attitude_bandwidth", "attitude_damping", "position_bandwidth", "position_damping"),
        )


def _non_negative(obj: Any, names: tuple[str, ...]) -> None:
    """Check and store as floats the finite, non-negative fields ``names`` of ``obj``."""
    for name in names:
        v = getattr(obj, name)
        x = number(v, name, ConfigError, allow_inf=True, allow_nan=True)
        if not 0 <= x < math.inf:
            raise ConfigError(f"{name}: expected a finite number >= 0, found {v!r}")
        object.__setattr__(obj, name, x)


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

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.sim import PDController, RigidBody, State
    >>> body = RigidBody(mass=50.0)
    >>> pd = PDController(body, target_attitude=[1, 0, 0, 0], target_position=[1.0, 0, 0])
    >>> at_origin = State(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    >>> pd(at_origin, 0.0).round(6).tolist()  # m w^2 x = 50 * 0.015^2 * 1 N along x
    [0.0, 0.0, 0.0, 0.01125, 0.0, 0.0]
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

    def __call__(self, state: State, t: float) -> FloatArray:  # noqa: ARG002 (the controller interface)
        """Body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` for ``state`` at time ``t``."""
        qe = quat_mul(self._qt_conj, state.attitude)
        sign = 1.0 if qe[0] >= 0 else -1.0
        torque = -self.body.inertia @ (self._kpa * 2 * sign * qe[1:] + self._kda * state.rate)
        f_inertial = -self._kpp * (state.position - self.target_position) - (
            self._kdp * state.velocity
        )
        f_body = quat_to_matrix(state.attitude).T @ f_inertial
        return np.concatenate([torque, f_body])


@dataclass(frozen=True)
class Integral:
    r"""The integral term of :class:`PIDController`, as a third closed-loop pole per loop.

    Each loop's PD pair of :class:`Gains` (bandwidth :math:`\omega`, damping
    :math:`\zeta`) keeps its place and gains a real pole at :math:`-p`:
    :math:`(s^2 + 2\zeta\omega s + \omega^2)(s + p)`, i.e. the gains
    :math:`k_p = \omega^2 + 2\zeta\omega p`, :math:`k_d = 2\zeta\omega + p`,
    :math:`k_i = \omega^2 p` (per unit inertia or mass). ``p = 0`` is the PD loop.

    The error is integrated only while it is inside its window (conditional
    integration), so that a large slew, where the thrusters saturate, winds nothing up.

    Attributes
    ----------
    attitude_rate : float
        :math:`p` of the attitude loop, rad/s (default 0: no integral).
    position_rate : float
        :math:`p` of the translation loop, rad/s (default 0).
    attitude_window_deg : float
        Integrate the attitude error while it is below this angle, degrees (default 10).
    position_window_m : float
        Integrate the position error while it is below this distance, m (default 1).

    Raises
    ------
    ConfigError
        A value that is not a finite number >= 0.

    Examples
    --------
    >>> from thrustalloc.sim import Integral
    >>> i = Integral(attitude_rate=0.01)
    >>> i.attitude_rate, i.position_rate, i.attitude_window_deg
    (0.01, 0.0, 10.0)
    """

    attitude_rate: float = 0.0
    position_rate: float = 0.0
    attitude_window_deg: float = 10.0
    position_window_m: float = 1.0

    def __post_init__(self) -> None:
        _non_negative(
            self, ("attitude_rate", "position_rate", "attitude_window_deg", "position_window_m")
        )


class PIDController(PDController):
    r"""PID control with feed-forward, in inertial space or in the Hill frame of an orbit.

    .. math::

        \tau_B = -J \left(k_{p,a} e_a + k_{d,a} \omega + k_{i,a} \textstyle\int e_a\right),
        \qquad e_a = 2\,\mathrm{sgn}(q_{e,w})\, q_{e,v}

        f_T = -m \left(k_{p,p} (r - r_t) + k_{d,p} v + k_{i,p} \textstyle\int (r - r_t)
        \right), \qquad f_B = R(q)^T C_{NT}(t) f_T

    with the gains of :class:`Integral` (the PD gains of :class:`PDController` when its
    rates are 0), ``T`` the frame of the position (inertial; or the Hill frame of
    ``orbit``, :math:`C_{NT} = R_z(nt)`), plus ``feedforward(state, t)``. The integrals
    are rectangle sums over the times of the calls; :meth:`reset` clears them.

    Parameters
    ----------
    body : RigidBody
        Mass and inertia the controller assumes.
    target_attitude : array_like, shape (4,)
        Unit quaternion ``[w, x, y, z]`` (body to inertial) to reach.
    target_position : array_like, shape (3,)
        Position to reach, m, in the frame of the position.
    gains : Gains, optional
        Bandwidths and damping ratios (default :class:`Gains`).
    integral : Integral, optional
        The integral term (default none).
    orbit : thrustalloc.sim.plant.HillFrame, optional
        Position and velocity are relative to this orbit, in its Hill frame.
    feedforward : callable, optional
        ``(state, t) -> wrench`` added to the output, e.g.
        ``Environment.feedforward(body)`` to cancel known disturbances and the orbit's
        relative motion.

    Examples
    --------
    >>> from thrustalloc.sim import RigidBody, State
    >>> ctrl = PIDController(RigidBody(), [1.0, 0, 0, 0], [0.0, 0, 0],
    ...                      integral=Integral(position_rate=0.005))
    >>> s = State(np.array([0.1, 0, 0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    >>> float(ctrl(s, 0.0)[3]), float(ctrl(s, 10.0)[3])  # N: the integral grows
    (-0.0018, -0.00185625)
    """

    def __init__(
        self,
        body: RigidBody,
        target_attitude: ArrayLike,
        target_position: ArrayLike,
        gains: Gains | None = None,
        *,
        integral: Integral | None = None,
        orbit: Any = None,
        feedforward: Callable[[State, float], ArrayLike] | None = None,
    ) -> None:
        super().__init__(body, target_attitude, target_position, gains)
        self.integral = integral or Integral()
        self.orbit = orbit
        self.feedforward = feedforward
        g, i = self.gains, self.integral
        wa, za, pa = g.attitude_bandwidth, g.attitude_damping, i.attitude_rate
        wp, zp, pp = g.position_bandwidth, g.position_damping, i.position_rate
        self._kpa = wa**2 + 2 * za * wa * pa
        self._kda = 2 * za * wa + pa
        self._kia = wa**2 * pa
        self._kpp = body.mass * (wp**2 + 2 * zp * wp * pp)
        self._kdp = body.mass * (2 * zp * wp + pp)
        self._kip = body.mass * wp**2 * pp
        self._window_a = 2 * math.sin(math.radians(i.attitude_window_deg) / 2)
        self.reset()

    def reset(self) -> None:
        """Clear the integrals (call before a new run)."""
        self._int_a = np.zeros(3)
        self._int_p = np.zeros(3)
        self._t_prev: float | None = None

    def __call__(self, state: State, t: float) -> FloatArray:
        """Body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` for ``state`` at time ``t``."""
        qe = quat_mul(self._qt_conj, state.attitude)
        e_a = (2.0 if qe[0] >= 0 else -2.0) * qe[1:]
        e_p = state.position - self.target_position
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        if np.linalg.norm(e_a) < self._window_a:  # |e_a| = 2 sin(angle / 2)
            self._int_a += e_a * dt
        if np.linalg.norm(e_p) < self.integral.position_window_m:
            self._int_p += e_p * dt
        J = self.body.inertia
        torque = -J @ (self._kpa * e_a + self._kda * state.rate + self._kia * self._int_a)
        f_t = -(self._kpp * e_p + self._kdp * state.velocity + self._kip * self._int_p)
        if self.orbit is not None:
            n_t = self.orbit.mean_motion * t
            c, s = math.cos(n_t), math.sin(n_t)
            f_t = np.array([c * f_t[0] - s * f_t[1], s * f_t[0] + c * f_t[1], f_t[2]])
        wrench = np.concatenate([torque, quat_to_matrix(state.attitude).T @ f_t])
        if self.feedforward is not None:
            wrench += np.asarray(self.feedforward(state, t), dtype=float)
        return wrench

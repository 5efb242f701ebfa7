r"""Disturbances: constant torque, constant force, gravity-gradient torque.

Each disturbance is a small frozen dataclass with SI units and one per-step method,
:meth:`wrench`, the body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m about the
centre of mass, N) it puts on the spacecraft in a given state. The integration kernel
evaluates the same equations inside every RK4 stage (``Environment.vector`` packs them);
:meth:`wrench` is what a controller's feed-forward or a test calls.

Gravity gradient
    For a rigid body of inertia :math:`J` (about its centre of mass, body frame) at
    :math:`r` from the centre of a body of gravitational parameter :math:`\mu`, with
    :math:`\hat r_B` the unit vector towards the spacecraft from the planet, in body
    axes:

    .. math:: \tau_{gg} = \frac{3\mu}{|r|^3}\, \hat r_B \times J \hat r_B
              = 3 n^2\, \hat r_B \times J \hat r_B \quad (|r| = R)

    The position is the reference orbit's, :math:`R(\cos nt, \sin nt, 0)` in the
    inertial frame, plus the Hill-frame offset when the translation is in the Hill frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import ConfigError
from thrustalloc.numeric import real_vector3
from thrustalloc.sim.attitude import quat_to_matrix
from thrustalloc.sim.body import State
from thrustalloc.sim.plant.hill import HillFrame, rotation_z, uncompiled

__all__ = ["FORCE_FRAMES", "ConstantForce", "ConstantTorque", "Disturbance", "GravityGradient"]

FloatArray = NDArray[np.float64]

#: Frames a :class:`ConstantForce` may be given in.
FORCE_FRAMES = ("translation", "body")


def translation_to_body(t: float, state: State, orbit: HillFrame | None) -> FloatArray:
    """Matrix turning translation-frame components into body components at ``t``.

    The translation frame is the Hill frame of ``orbit``, or inertial without one.
    """
    body_to_inertial = quat_to_matrix(state.attitude)
    if orbit is None:
        return body_to_inertial.T
    return body_to_inertial.T @ rotation_z(orbit.mean_motion * float(t))


@dataclass(frozen=True)
class ConstantTorque:
    """A constant torque in the body frame (e.g. a leak or solar pressure on a fixed array).

    Attributes
    ----------
    torque : array_like, shape (3,)
        Body frame, about the centre of mass, N·m (default zero).

    Raises
    ------
    ConfigError
        Not 3 finite numbers.

    Examples
    --------
    >>> from thrustalloc.sim import State
    >>> d = ConstantTorque([0.0, 0.0, 1e-5])
    >>> d.wrench(0.0, State.from_vector(np.r_[np.zeros(6), 1.0, np.zeros(6)]), np.eye(3))
    array([0.e+00, 0.e+00, 1.e-05, 0.e+00, 0.e+00, 0.e+00])
    """

    torque: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque", real_vector3(self.torque, "constant torque"))

    def wrench(  # the disturbance interface: a constant torque needs none of it
        self,
        t: float,
        state: State,
        inertia: ArrayLike,
        orbit: HillFrame | None = None,
    ) -> FloatArray:
        """Body-frame wrench in ``state`` at time ``t`` (s): ``[torque, 0]``."""
        return np.concatenate([self.torque, np.zeros(3)])


@dataclass(frozen=True)
class ConstantForce:
    """A constant force on the centre of mass, fixed in the body or translation frame.

    Attributes
    ----------
    force : array_like, shape (3,)
        N (default zero).
    frame : {"translation", "body"}
        ``"translation"`` (default): fixed in the frame of the position (the Hill frame
        of the plant's orbit, or inertial without one), e.g. differential drag;
        ``"body"``: fixed to the body, e.g. a leaking valve (no torque: it acts on the
        centre of mass).

    Raises
    ------
    ConfigError
        Not 3 finite numbers, or an unknown frame.

    Examples
    --------
    >>> from thrustalloc.sim import State
    >>> turned = State.from_vector(np.r_[np.zeros(6), np.sqrt(0.5), 0, 0, np.sqrt(0.5), 0, 0, 0])
    >>> d = ConstantForce([1e-4, 0.0, 0.0])  # inertial x, seen from a body turned 90° about z
    >>> np.round(d.wrench(0.0, turned, np.eye(3)), 12) + 0.0
    array([ 0.    ,  0.    ,  0.    ,  0.    , -0.0001,  0.    ])
    """

    force: FloatArray = field(default_factory=lambda: np.zeros(3))
    frame: Literal["translation", "body"] = "translation"

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", real_vector3(self.force, "constant force"))
        if self.frame not in FORCE_FRAMES:
            raise ConfigError(
                f"constant force frame: unknown {self.frame!r}; valid choices: "
                + ", ".join(repr(f) for f in FORCE_FRAMES)
            )

    def wrench(
        self,
        t: float,
        state: State,
        inertia: ArrayLike,
        orbit: HillFrame | None = None,
    ) -> FloatArray:
        """Body-frame wrench in ``state`` at time ``t`` (s): ``[0, force in body axes]``."""
        f = (
            self.force
            if self.frame == "body"
            else translation_to_body(t, state, orbit) @ self.force
        )
        return np.concatenate([np.zeros(3), f])


@dataclass(frozen=True)
class GravityGradient:
    """The gravity-gradient torque of a circular orbit (module docstring).

    Attributes
    ----------
    orbit : HillFrame
        The orbit (radius and ``mu``; its model does not matter here). Default
        :class:`HillFrame` ``()``, 400 km about the Earth. When the plant also moves in a
        Hill frame, the two orbits must be the same.

    Raises
    ------
    ConfigError
        ``orbit`` not a :class:`HillFrame`.

    Examples
    --------
    >>> from thrustalloc.sim.attitude import quat_from_axis_angle
    >>> from thrustalloc.sim.body import State
    >>> q = quat_from_axis_angle([0.0, 0.0, 1.0], np.radians(30))  # pitched in the orbit plane
    >>> s = State(np.zeros(3), np.zeros(3), q, np.zeros(3))
    >>> gg = GravityGradient()
    >>> gg.wrench(0.0, s, np.diag([3.333, 3.333, 1.333]))[:3]  # round about z: no torque
    array([0., 0., 0.])
    >>> tau = gg.wrench(0.0, s, np.diag([1.333, 3.333, 3.333]))[:3]
    >>> n = gg.orbit.mean_motion  # tau_z = -3 n^2 (J_y - J_x) sin(2 * 30°) / 2
    >>> round(float(tau[2] / (-3 * n**2 * (3.333 - 1.333) * np.sin(np.radians(60)) / 2)), 12)
    1.0
    """

    orbit: HillFrame = field(default_factory=HillFrame)

    def __post_init__(self) -> None:
        if not isinstance(self.orbit, HillFrame):
            raise ConfigError(
                f"gravity gradient orbit: expected a HillFrame, found {type(self.orbit).__name__}"
            )

    def wrench(
        self, t: float, state: State, inertia: ArrayLike, orbit: HillFrame | None = None
    ) -> FloatArray:
        """Body-frame wrench ``[torque, 0]`` at time ``t`` (s), N·m.

        Parameters
        ----------
        t : float
            Time, s (the orbit's angle is ``n t``).
        state : State
            Attitude (and, when ``orbit`` is given, the Hill-frame position offset).
        inertia : array_like, shape (3, 3)
            About the centre of mass, body frame, kg·m².
        orbit : HillFrame, optional
            The plant's orbit when its position is Hill-frame relative.
        """
        from thrustalloc.sim import _kernel

        J = np.asarray(inertia, dtype=float)
        out = np.empty(3)
        uncompiled(_kernel.gravity_gradient)(  # type: ignore[operator]
            self.orbit.mean_motion,
            self.orbit.radius,
            float(t),
            np.asarray(state.position, dtype=float),
            orbit is not None,
            np.asarray(state.attitude, dtype=float),
            J,
            out,
        )
        return np.concatenate([out, np.zeros(3)])


#: The disturbances an :class:`~thrustalloc.sim.plant.Environment` takes.
Disturbance = ConstantTorque | ConstantForce | GravityGradient

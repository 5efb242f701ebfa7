"""The environment of the plant: an orbit (Hill-frame translation) and disturbances.

:class:`Environment` gathers a :class:`~thrustalloc.sim.plant.HillFrame` and any
:mod:`disturbances <thrustalloc.sim.plant.disturbances>`, checks that they agree, and
hands them to the plant in two forms: :meth:`Environment.vector`, the packed parameters
the integration kernel evaluates inside every RK4 stage, and the per-step Python calls
:meth:`Environment.acceleration` and :meth:`Environment.wrench` (for feed-forward,
tests and plots).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from thrustalloc.errors import ConfigError
from thrustalloc.sim.body import RigidBody, State
from thrustalloc.sim.plant.disturbances import (
    ConstantForce,
    ConstantTorque,
    GravityGradient,
    translation_to_body,
)
from thrustalloc.sim.plant.hill import HillFrame

__all__ = ["Environment"]

FloatArray = NDArray[np.float64]

_KINDS = (ConstantTorque, ConstantForce, GravityGradient)


@dataclass(frozen=True)
class Environment:
    """An orbit for the translation and the disturbances acting on the plant.

    Attributes
    ----------
    orbit : HillFrame or None
        With an orbit, the plant's position and velocity are relative to the orbit's
        reference point, in its Hill frame, and move by its model (CW or nonlinear);
        thrust is turned from body to Hill axes through the inertial attitude and the
        frame angle ``n t``. None (default): free space, inertial position.
    disturbances : sequence
        :class:`ConstantTorque`, :class:`ConstantForce` and :class:`GravityGradient`
        objects (default none); constant ones add up.

    Raises
    ------
    ConfigError
        An item that is not a disturbance, more than one gravity gradient, or a gravity
        gradient whose orbit is not the environment's.

    Examples
    --------
    >>> from thrustalloc.sim import RigidBody, State
    >>> from thrustalloc.sim.plant import ConstantTorque, HillFrame
    >>> env = Environment(HillFrame(), [ConstantTorque([0.0, 0.0, 2e-5])])
    >>> s = State(np.array([10.0, 0, 0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    >>> env.acceleration(0.0, s, RigidBody())  # 3 n^2 x: the radial pull of CW
    array([3.83997151e-05, 0.00000000e+00, 0.00000000e+00])
    >>> env.wrench(0.0, s, RigidBody())[:3]
    array([0.e+00, 0.e+00, 2.e-05])
    """

    orbit: HillFrame | None = None
    disturbances: Sequence[ConstantTorque | ConstantForce | GravityGradient] = ()

    def __post_init__(self) -> None:
        if self.orbit is not None and not isinstance(self.orbit, HillFrame):
            raise ConfigError(
                f"environment orbit: expected a HillFrame or None, found "
                f"{type(self.orbit).__name__}"
            )
        items = tuple(self.disturbances)
        for i, d in enumerate(items):
            if not isinstance(d, _KINDS):
                raise ConfigError(
                    f"disturbances[{i}]: expected ConstantTorque, ConstantForce or "
                    f"GravityGradient, found {type(d).__name__}"
                )
        gg = [d for d in items if isinstance(d, GravityGradient)]
        if len(gg) > 1:
            raise ConfigError("disturbances: give at most one GravityGradient")
        if gg and self.orbit is not None and not _same_orbit(gg[0].orbit, self.orbit):
            raise ConfigError(
                "gravity gradient: its orbit (radius, mu) differs from the environment's "
                "orbit; give GravityGradient(orbit=<the environment's orbit>)"
            )
        object.__setattr__(self, "disturbances", items)

    def vector(self) -> FloatArray:
        """The kernel's environment vector (``thrustalloc.sim._kernel.ENV_*``), read-only."""
        from thrustalloc.sim import _kernel as k

        env = np.zeros(k.ENV_SIZE)
        if self.orbit is not None:
            env[k.ENV_HILL] = self.orbit.model_code
            env[k.ENV_HILL_N] = self.orbit.mean_motion
            env[k.ENV_HILL_R] = self.orbit.radius
        for d in self.disturbances:
            if isinstance(d, ConstantTorque):
                env[k.ENV_TORQUE_B : k.ENV_TORQUE_B + 3] += d.torque
            elif isinstance(d, ConstantForce):
                at = k.ENV_FORCE_B if d.frame == "body" else k.ENV_FORCE
                env[at : at + 3] += d.force
            else:
                env[k.ENV_GG] = 1.0
                env[k.ENV_GG_N] = d.orbit.mean_motion
                env[k.ENV_GG_R] = d.orbit.radius
        env.setflags(write=False)
        return env

    def wrench(self, t: float, state: State, body: RigidBody) -> FloatArray:
        """Body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` of the disturbances, N·m and N.

        The orbit's own motion (the Hill-frame accelerations) is not a wrench: see
        :meth:`acceleration`.
        """
        total = np.zeros(6)
        for d in self.disturbances:
            total += d.wrench(t, state, body.inertia, self.orbit)
        return total

    def acceleration(self, t: float, state: State, body: RigidBody) -> FloatArray:
        """Acceleration of the centre of mass without thrust, translation frame, m/s².

        The Hill-frame motion of the orbit (if any) plus the disturbance forces over the
        mass; the frame is the Hill frame with an orbit, else inertial.
        """
        force_b = self.wrench(t, state, body)[3:]
        a = translation_to_body(t, state, self.orbit).T @ force_b / body.mass
        if self.orbit is not None:
            a = a + self.orbit.acceleration(state.position, state.velocity)
        return a

    def feedforward(self, body: RigidBody) -> Callable[[State, float], FloatArray]:
        """A controller term that cancels this environment: ``(state, t) -> wrench``.

        It asks for the opposite of :meth:`wrench` plus the force that cancels the
        orbit's acceleration, ``-m a``, in body axes, so that the loop it is added to sees
        free space.

        Examples
        --------
        >>> from thrustalloc.sim import RigidBody, State
        >>> from thrustalloc.sim.plant import HillFrame
        >>> ff = Environment(HillFrame()).feedforward(RigidBody(mass=50.0))
        >>> s = State(np.array([10.0, 0, 0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
        >>> ff(s, 0.0)[3:]  # N: hold 10 m above the reference point against CW
        array([-0.00191999, -0.        , -0.        ])
        """

        def cancel(state: State, t: float) -> FloatArray:
            w = -self.wrench(t, state, body)
            if self.orbit is not None:
                a = self.orbit.acceleration(state.position, state.velocity)
                w[3:] -= body.mass * (translation_to_body(t, state, self.orbit) @ a)
            return w

        return cancel


def _same_orbit(a: HillFrame, b: HillFrame) -> bool:
    return bool(np.isclose(a.radius, b.radius, rtol=1e-12) and np.isclose(a.mu, b.mu, rtol=1e-12))

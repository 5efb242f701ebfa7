"""The parts of a run built from a scenario: the plant and the controller with its sensors.

:func:`assemble` turns a :class:`~thrustalloc.sim.Scenario` into what
:func:`~thrustalloc.sim.run` flies: a :class:`~thrustalloc.sim.body.Plant` with the
scenario's environment (orbit and disturbances), execution errors and valve response,
and a controller that sees the state through the scenario's sensors.

The controller is the :class:`~thrustalloc.sim.PDController` of the scenario's gains
when the scenario has no orbit, no integral term (or one of zero rates) and no
feed-forward, so that such a scenario flies bit for bit as before these models existed;
otherwise a
:class:`~thrustalloc.sim.PIDController` with the orbit (the position is then Hill-frame
relative), the integral term, and ``Environment.feedforward`` when asked.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from numpy.typing import ArrayLike

from thrustalloc.sim.body import Plant, State
from thrustalloc.sim.controller import PDController, PIDController
from thrustalloc.sim.plant import NoisySensors
from thrustalloc.sim.scenario import Scenario

__all__ = ["Assembly", "Measured", "assemble", "describe_models", "scenario_controller"]

#: A controller: ``(state, t) -> wrench``.
Controller = Callable[[State, float], ArrayLike]


class Measured:
    """A controller that sees the state through noisy sensors.

    Parameters
    ----------
    controller : callable
        ``(state, t) -> wrench``.
    sensors : NoisySensors
        Gives ``measure(state)``.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.sim import RigidBody
    >>> from thrustalloc.sim.plant import SensorNoise
    >>> pd = PDController(RigidBody(), [1.0, 0, 0, 0], [0.0, 0, 0])
    >>> ctrl = Measured(pd, SensorNoise(position=0.01, seed=1).sensors())
    >>> s = State(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    >>> bool(np.all(ctrl(s, 0.0)[:3] == 0.0)), bool(np.any(ctrl(s, 0.0)[3:] != 0.0))
    (True, True)
    """

    def __init__(self, controller: Controller, sensors: NoisySensors) -> None:
        self.controller = controller
        self.sensors = sensors

    def reset(self) -> None:
        """Start the noise stream again and reset the controller (if it can be)."""
        self.sensors.reset()
        reset = getattr(self.controller, "reset", None)
        if callable(reset):
            reset()

    def __call__(self, state: State, t: float) -> ArrayLike:
        """The controller's wrench for the measured ``state`` at time ``t``."""
        return self.controller(self.sensors.measure(state), t)


@dataclass(frozen=True, eq=False)
class Assembly:
    """What :func:`assemble` builds: the plant and the controller a run flies.

    Attributes
    ----------
    plant : Plant
        Body, true thrusters and the scenario's plant models.
    controller : callable
        ``(state, t) -> wrench`` for the true state (sensors inside).
    """

    plant: Plant
    controller: Controller


def scenario_controller(scenario: Scenario) -> Controller:
    """The controller the scenario asks for (module docstring), without its sensors.

    Examples
    --------
    >>> from thrustalloc.sim import Integral, default_scenario
    >>> type(scenario_controller(default_scenario())).__name__
    'PDController'
    >>> sc = default_scenario(integral=Integral(attitude_rate=0.01))
    >>> type(scenario_controller(sc)).__name__
    'PIDController'
    """
    sc = scenario
    i = sc.integral
    no_integral = i is None or (i.attitude_rate == 0.0 and i.position_rate == 0.0)
    if sc.orbit is None and no_integral and not sc.feedforward:
        return PDController(sc.body, sc.target_attitude, sc.target_position, sc.gains)
    env = sc.environment
    feedforward = env.feedforward(sc.body) if sc.feedforward and env is not None else None
    return PIDController(
        sc.body,
        sc.target_attitude,
        sc.target_position,
        sc.gains,
        integral=sc.integral,
        orbit=sc.orbit,
        feedforward=feedforward,
    )


def assemble(
    scenario: Scenario, *, controller: Controller | None = None, compiled: bool = True
) -> Assembly:
    """The plant and the controller of one run of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        The manoeuvre and its plant models.
    controller : callable, optional
        ``(state, t) -> wrench``; default :func:`scenario_controller`. Either way it
        sees the state through the scenario's sensors, and it is reset first when it
        has a ``reset()`` (a PID's integrals start from zero each run).
    compiled : bool
        Integrate with the numba kernel.

    Returns
    -------
    Assembly

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario
    >>> from thrustalloc.sim.plant import ExecutionErrors, HillFrame
    >>> parts = assemble(default_scenario(orbit=HillFrame(), errors=ExecutionErrors(sigma=1e-4)))
    >>> parts.plant.env is not None, parts.plant.errors is not None
    (True, True)
    """
    sc = scenario
    ctrl = scenario_controller(sc) if controller is None else controller
    if sc.sensors is not None:
        ctrl = Measured(ctrl, sc.sensors.sensors())
    reset = getattr(ctrl, "reset", None)
    if callable(reset):
        reset()
    plant = Plant(
        sc.thrusters or sc.layout,
        sc.body,
        sc.dynamics_step,
        sc.thrust_scale,
        compiled=compiled,
        environment=sc.environment,
        errors=sc.errors,
        response=sc.response,
    )
    return Assembly(plant, ctrl)


def describe_models(scenario: Scenario) -> list[str]:
    """One line per plant model of ``scenario`` that is not ideal, for tables.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario
    >>> from thrustalloc.sim.plant import ExecutionErrors, HillFrame
    >>> describe_models(default_scenario(orbit=HillFrame(), errors=ExecutionErrors(sigma=1e-4)))
    ['orbit: cw, radius 6778137 m, mean motion 0.0011314 rad/s (Hill-frame position)', \
'execution errors: sigma 0.0001 N, relative 0, angle 0 rad, seed 0']
    """
    sc = scenario
    out = []
    if sc.orbit is not None:
        o = sc.orbit
        out.append(
            f"orbit: {o.model}, radius {o.radius:.0f} m, mean motion {o.mean_motion:.5g} rad/s "
            "(Hill-frame position)"
        )
    for d in sc.disturbances:
        out.append(f"disturbance: {_disturbance_text(d)}")
    if sc.errors is not None and not sc.errors.exact:
        e = sc.errors
        out.append(
            f"execution errors: sigma {e.sigma:g} N, relative {e.relative:g}, angle "
            f"{e.angle:g} rad, seed {e.seed}"
        )
    if sc.response is not None and not sc.response.ideal:
        r = sc.response
        out.append(
            f"thruster response: rise {r.rise_time:g} s, fall {r.fall_time:g} s, minimum "
            f"impulse bit {r.min_impulse_bit:g} N·s"
        )
    if sc.sensors is not None:
        s = sc.sensors
        out.append(
            f"sensor noise: attitude {s.attitude:g} rad, rate {s.rate:g} rad/s, position "
            f"{s.position:g} m, velocity {s.velocity:g} m/s, seed {s.seed}"
        )
    if sc.integral is not None or sc.feedforward:
        i = sc.integral
        rates = "none" if i is None else f"{i.attitude_rate:g}/{i.position_rate:g} rad/s"
        out.append(
            f"controller: integral rates (attitude/position) {rates}, feed-forward "
            f"{'on' if sc.feedforward else 'off'}"
        )
    return out


def _disturbance_text(d: Any) -> str:
    name = type(d).__name__
    if name == "ConstantTorque":
        return f"constant torque {d.torque.tolist()} N·m (body)"
    if name == "ConstantForce":
        return f"constant force {d.force.tolist()} N ({d.frame})"
    return "gravity gradient"

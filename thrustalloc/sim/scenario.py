"""Scenarios: the manoeuvre, the plant, the controller gains, pulses and events.

:func:`default_scenario` is the built-in manoeuvre: the paper16 layout (0.04 N
thrusters) on a 50 kg body, a 90° slew about the body z axis with a 5 m translation
along inertial x, 600 s at 10 Hz control with a 1 ms dynamics step. A
:class:`Scenario` checks itself when built; scenario files are read by
:func:`~thrustalloc.sim.load_scenario` (:mod:`thrustalloc.sim.scenario_file`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.files import load_config
from thrustalloc.numeric import number, real_array, real_vector3
from thrustalloc.sim.attitude import quat_from_axis_angle, unit_quaternion
from thrustalloc.sim.body import RigidBody, State
from thrustalloc.sim.controller import Gains, Integral
from thrustalloc.sim.events import Event
from thrustalloc.sim.plant import (
    Environment,
    ExecutionErrors,
    HillFrame,
    SensorNoise,
    ThrusterResponse,
)
from thrustalloc.sim.scenario_limits import (
    MAX_CONTROL_STEPS,
    MAX_DAMPING,
    MAX_DYNAMICS_STEPS,
    MAX_MAGNITUDE,
    MAX_RECORD_BYTES,
    MIN_TIME_STEP,
    check_gains,
    check_magnitudes,
    check_sizes,
    check_timing,
)

__all__ = [
    "MAX_CONTROL_STEPS",
    "MAX_DAMPING",
    "MAX_DYNAMICS_STEPS",
    "MAX_MAGNITUDE",
    "MAX_RECORD_BYTES",
    "MIN_TIME_STEP",
    "Scenario",
    "Settling",
    "at_rest",
    "default_scenario",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Settling:
    """Thresholds of the settling time.

    The settling time is the first control step from which, to the end of the run,
    the attitude error stays at or below ``attitude_deg`` and the position error at or
    below ``position_m``; a run that ends outside them never settled.

    Examples
    --------
    >>> from thrustalloc.sim import Settling
    >>> Settling(attitude_deg=1.0)
    Settling(attitude_deg=1.0, position_m=0.05)
    """

    attitude_deg: float = 0.5
    position_m: float = 0.05

    def __post_init__(self) -> None:
        for name in ("attitude_deg", "position_m"):
            v = getattr(self, name)
            x = number(v, f"settling {name}", ConfigError, allow_inf=True, allow_nan=True)
            if not 0 < x < math.inf:
                raise ConfigError(f"settling {name}: expected a positive number, found {v!r}")
            object.__setattr__(self, name, x)


def at_rest() -> State:
    """At rest at the origin with the identity attitude (the default initial state).

    Examples
    --------
    >>> at_rest().attitude.tolist()
    [1.0, 0.0, 0.0, 0.0]
    """
    z = np.zeros(3)
    return State(z, z.copy(), np.array([1.0, 0.0, 0.0, 0.0]), z.copy())


@dataclass(frozen=True, eq=False)
class Scenario:
    """One manoeuvre: plant, controller, targets, timing, pulses and events.

    Attributes
    ----------
    layout : ThrusterConfig
        The thrusters the allocator knows.
    body : RigidBody
        Mass, inertia and true centre of mass.
    duration, control_period, dynamics_step : float
        Run length, control period and longest RK4 step, s. The duration is a whole
        number of control periods.
    initial : State
        State at ``t = 0``.
    target_attitude : ndarray, shape (4,)
        Unit quaternion to reach.
    target_position : ndarray, shape (3,)
        Position to reach, m: inertial, or in the Hill frame of ``orbit``.
    gains : Gains
        PD controller gains.
    settling : Settling
        Thresholds of the settling time.
    orbit : HillFrame or None
        Circular reference orbit: position and target are then relative to it, in its
        Hill frame (``thrustalloc.sim.plant``); None (default): free space.
    disturbances : tuple
        ``ConstantTorque``, ``ConstantForce`` and ``GravityGradient`` objects.
    errors, response, sensors : ExecutionErrors, ThrusterResponse, SensorNoise or None
        Execution errors per firing, valve response, sensor noise (None: ideal).
    integral : Integral or None
        Integral action of the controller (None: PD).
    feedforward : bool
        The controller cancels the modelled orbit and disturbances (default False).
    pulses : mapping or None
        Keyword arguments of ``thrustalloc.pulses.PulseModulator`` (besides ``f_max``
        and ``period``); None for continuous thrust.
    events : tuple of Event
        Thruster failures.
    allocators : tuple of str or None
        Allocators to run; None for every registered one.
    options : mapping
        Allocator options by allocator name.
    thrusters : ThrusterConfig or None
        The thrusters as they really are (misaligned directions, say); None means
        ``layout``.
    thrust_scale : ndarray, shape (n,), or None
        True thrust over commanded thrust, per thruster; None for exact thrusters.
    name : str
        Label for tables.
    dispersions : Dispersions or None
        What a campaign disperses (:func:`~thrustalloc.sim.campaign`); None for its
        defaults. A single run ignores it.
    sources : tuple of str
        The files the scenario was read from (the scenario file, its layout file),
        as resolved paths; empty for a scenario built in Python.

    Notes
    -----
    Sizes are bounded before any run, so a run cannot exhaust memory or time unseen:
    control period and dynamics step at least ``MIN_TIME_STEP``, at most
    ``MAX_CONTROL_STEPS`` control steps and ``MAX_DYNAMICS_STEPS`` RK4 steps,
    a record of at most ``MAX_RECORD_BYTES``; each loop's bandwidth at most the
    Nyquist frequency ``pi / control_period`` (a loop sampled every period cannot be
    faster) and its damping ratio at most ``MAX_DAMPING``; the numbers of the body,
    the initial state, the target and the thrust scale at most ``MAX_MAGNITUDE``
    (mass and principal inertias at least its inverse).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.sim import Scenario
    >>> sc = Scenario(layout=ta.load_config("paper16"), duration=2.0, control_period=0.1)
    >>> sc.steps, sc.layout.n, sc.dynamics_step
    (20, 16, 0.001)
    """

    layout: ThrusterConfig
    body: RigidBody = field(default_factory=RigidBody)
    duration: float = 600.0
    control_period: float = 0.1
    dynamics_step: float = 0.001
    initial: State = field(default_factory=at_rest)
    target_attitude: FloatArray = field(
        default_factory=lambda: quat_from_axis_angle([0, 0, 1], math.pi / 2)
    )
    target_position: FloatArray = field(default_factory=lambda: np.array([5.0, 0.0, 0.0]))
    gains: Gains = field(default_factory=Gains)
    settling: Settling = field(default_factory=Settling)
    orbit: HillFrame | None = None
    disturbances: tuple[Any, ...] = ()
    errors: ExecutionErrors | None = None
    response: ThrusterResponse | None = None
    sensors: SensorNoise | None = None
    integral: Integral | None = None
    feedforward: bool = False
    pulses: Mapping[str, Any] | None = None
    events: tuple[Event, ...] = ()
    allocators: tuple[str, ...] | None = None
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    thrusters: ThrusterConfig | None = None
    thrust_scale: FloatArray | None = None
    name: str = "scenario"
    dispersions: Any = None
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.layout, ThrusterConfig):
            raise ConfigError(
                f"layout: expected a ThrusterConfig, found {type(self.layout).__name__}"
            )
        self._check_timing()
        self._check_sizes()
        check_gains(self.gains, self.control_period)
        if not isinstance(self.sources, tuple) or not all(
            isinstance(x, str) for x in self.sources
        ):
            raise ConfigError(f"sources: expected a tuple of file names, found {self.sources!r}")
        object.__setattr__(
            self, "target_attitude", unit_quaternion(self.target_attitude, "target attitude")
        )
        self._check_body_and_state()
        self._check_arrays()
        object.__setattr__(self, "events", tuple(self.events))
        self._check_events()
        if self.thrusters is not None and self.thrusters.n != self.layout.n:
            raise ConfigError(
                f"thrusters: the true layout has {self.thrusters.n} thrusters, the "
                f"allocator's {self.layout.n}"
            )
        if self.pulses is not None and not isinstance(self.pulses, Mapping):
            raise ConfigError(
                f"pulses: expected a mapping of PulseModulator options, found "
                f"{type(self.pulses).__name__}"
            )
        self._check_models()

    def _check_models(self) -> None:
        """The plant models and the integral term: each of its type (each checks itself)."""
        kinds = {"orbit": HillFrame, "errors": ExecutionErrors, "response": ThrusterResponse}
        kinds.update(sensors=SensorNoise, integral=Integral)
        for name, kind in kinds.items():
            v = getattr(self, name)
            if v is not None and not isinstance(v, kind):
                raise ConfigError(f"{name}: expected {kind.__name__} or None, found {v!r}")
        env = Environment(self.orbit, self.disturbances)  # checks the disturbances
        object.__setattr__(self, "disturbances", env.disturbances)
        if not isinstance(self.feedforward, bool):
            raise ConfigError(f"feedforward: expected True or False, found {self.feedforward!r}")

    @property
    def environment(self) -> Environment | None:
        """The orbit and disturbances for the plant, or None when there are neither."""
        if self.orbit is None and not self.disturbances:
            return None
        return Environment(self.orbit, self.disturbances)

    def _check_timing(self) -> None:
        """Duration, periods: positive, the step within the period, whole periods."""
        timing = check_timing(self.duration, self.control_period, self.dynamics_step)
        for what, x in zip(("duration", "control_period", "dynamics_step"), timing):
            object.__setattr__(self, what, x)

    def _check_sizes(self) -> None:
        """RK4 steps and record bytes within their limits (the step count is checked)."""
        check_sizes(
            self.steps, self.duration, self.control_period, self.dynamics_step, self.layout.n
        )

    def _check_body_and_state(self) -> None:
        """The body and the initial state: of their types, finite, a unit attitude."""
        if not isinstance(self.body, RigidBody):
            raise ConfigError(f"body: expected a RigidBody, found {type(self.body).__name__}")
        if not isinstance(self.initial, State):
            raise ConfigError(f"initial: expected a State, found {type(self.initial).__name__}")
        for what in ("position", "velocity", "rate"):
            real_vector3(getattr(self.initial, what), f"initial {what}")
        unit_quaternion(self.initial.attitude, "initial attitude")
        check_magnitudes(self.body, self.initial, self.target_position, self.thrust_scale)

    def _check_arrays(self) -> None:
        """Thrust scale and target position: finite, of their shapes, made read-only."""
        if self.thrust_scale is not None:
            sc = real_array(self.thrust_scale, "thrust_scale", ConfigError)
            if sc.shape != (self.layout.n,) or not np.all(np.isfinite(sc)) or sc.min() < 0:
                raise ConfigError(
                    f"thrust_scale: expected {self.layout.n} finite factors >= 0, found "
                    f"{sc.tolist()}"
                )
            sc.setflags(write=False)
            object.__setattr__(self, "thrust_scale", sc)
        object.__setattr__(
            self, "target_position", real_vector3(self.target_position, "target position")
        )

    def _check_events(self) -> None:
        """Every event an Event, of a thruster of the layout, within the run."""
        for ev in self.events:
            if not isinstance(ev, Event):
                raise ConfigError(f"events: expected Event objects, found {type(ev).__name__}")
            ev.index(self.layout)
            if ev.time > self.duration:
                raise ConfigError(
                    f"event {ev.kind!r} of {ev.thruster!r} at {ev.time:g} s: after the end "
                    f"of the run ({self.duration:g} s)"
                )

    @property
    def steps(self) -> int:
        """Number of control steps."""
        return round(self.duration / self.control_period)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def default_scenario(**changes: Any) -> Scenario:
    """The built-in manoeuvre on paper16 (see the module docstring).

    ``changes`` override fields of :class:`Scenario`.

    Examples
    --------
    >>> sc = default_scenario(duration=10.0)
    >>> sc.name, sc.layout.n, sc.steps
    ('paper16 slew', 16, 100)
    """
    fields = {"layout": load_config("paper16"), "name": "paper16 slew"}
    fields.update(changes)
    return Scenario(**fields)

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
from thrustalloc.sim.body import RigidBody, State, quat_from_axis_angle, unit_quaternion
from thrustalloc.sim.controller import Gains
from thrustalloc.sim.events import Event

__all__ = ["Scenario", "Settling", "at_rest", "default_scenario"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Settling:
    """Thresholds of the settling time.

    The settling time is the first control step from which, to the end of the run,
    the attitude error stays at or below ``attitude_deg`` and the position error at or
    below ``position_m``; a run that ends outside them never settled.
    """

    attitude_deg: float = 0.5
    position_m: float = 0.05

    def __post_init__(self) -> None:
        for name in ("attitude_deg", "position_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < math.inf):
                raise ConfigError(f"settling {name}: expected a positive number, found {v!r}")
            object.__setattr__(self, name, float(v))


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
        Inertial position to reach, m.
    gains : Gains
        PD controller gains.
    settling : Settling
        Thresholds of the settling time.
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
        What a campaign disperses (:mod:`thrustalloc.sim.campaign`); None for its
        defaults. A single run ignores it.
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
    pulses: Mapping[str, Any] | None = None
    events: tuple[Event, ...] = ()
    allocators: tuple[str, ...] | None = None
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    thrusters: ThrusterConfig | None = None
    thrust_scale: FloatArray | None = None
    name: str = "scenario"
    dispersions: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.layout, ThrusterConfig):
            raise ConfigError(
                f"layout: expected a ThrusterConfig, found {type(self.layout).__name__}"
            )
        self._check_timing()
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

    def _check_timing(self) -> None:
        """Duration, periods: positive, the step within the period, whole periods."""
        for what in ("duration", "control_period", "dynamics_step"):
            v = getattr(self, what)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < math.inf):
                raise ConfigError(f"{what}: expected a positive number of seconds, found {v!r}")
            object.__setattr__(self, what, float(v))
        if self.dynamics_step > self.control_period:
            raise ConfigError(
                f"dynamics_step {self.dynamics_step:g} s: must not exceed the control "
                f"period {self.control_period:g} s"
            )
        steps = self.duration / self.control_period
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError(
                f"duration {self.duration:g} s: not a whole number of control periods of "
                f"{self.control_period:g} s; use e.g. {round(steps) * self.control_period:g}"
            )

    def _check_body_and_state(self) -> None:
        """The body and the initial state: of their types, finite, a unit attitude."""
        if not isinstance(self.body, RigidBody):
            raise ConfigError(f"body: expected a RigidBody, found {type(self.body).__name__}")
        if not isinstance(self.initial, State):
            raise ConfigError(f"initial: expected a State, found {type(self.initial).__name__}")
        for what in ("position", "velocity", "rate"):
            v = np.asarray(getattr(self.initial, what), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ConfigError(
                    f"initial {what}: expected 3 finite numbers, found {np.asarray(v).tolist()}"
                )
        unit_quaternion(self.initial.attitude, "initial attitude")

    def _check_arrays(self) -> None:
        """Thrust scale and target position: finite, of their shapes, made read-only."""
        if self.thrust_scale is not None:
            sc = np.array(self.thrust_scale, dtype=float)
            if sc.shape != (self.layout.n,) or not np.all(np.isfinite(sc)) or sc.min() < 0:
                raise ConfigError(
                    f"thrust_scale: expected {self.layout.n} finite factors >= 0, found "
                    f"{sc.tolist()}"
                )
            sc.setflags(write=False)
            object.__setattr__(self, "thrust_scale", sc)
        tp = np.array(self.target_position, dtype=float)
        if tp.shape != (3,) or not np.all(np.isfinite(tp)):
            raise ConfigError(f"target position: expected 3 finite numbers, found {tp.tolist()}")
        tp.setflags(write=False)
        object.__setattr__(self, "target_position", tp)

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

"""Scenarios: the manoeuvre, the plant, the controller gains, pulses and events.

:func:`default_scenario` is the built-in manoeuvre: the paper16 layout (0.04 N
thrusters) on a 50 kg body, a 90° slew about the body z axis with a 5 m translation
along inertial x, 600 s at 10 Hz control with a 1 ms dynamics step.
:func:`load_scenario` reads the same from a TOML file; every key is optional except
where noted, and unknown keys are errors::

    name = "slew"                   # shown in tables
    layout = "paper16"              # built-in name or file (relative to this file)
    duration = 600.0                # s
    control_period = 0.1            # s
    dynamics_step = 0.001           # s, at most the control period
    allocators = ["lp", "qp"]       # default: every registered allocator

    [plant]
    mass = 50.0                     # kg
    inertia = [1.333, 3.333, 3.333] # kg·m², diagonal or a 3x3 list
    com = [0.0, 0.0, 0.0]           # true centre of mass (default: the layout's)

    [initial]                       # default: at rest at the origin, identity attitude
    position = [0, 0, 0]
    velocity = [0, 0, 0]
    attitude = [1, 0, 0, 0]         # unit quaternion [w, x, y, z] or
                                    # {axis = [0, 0, 1], angle_deg = 0}
    rate = [0, 0, 0]                # rad/s, body frame

    [target]
    attitude = {axis = [0, 0, 1], angle_deg = 90}
    position = [5, 0, 0]

    [controller]                    # see Gains
    attitude_bandwidth = 0.05
    attitude_damping = 0.9
    position_bandwidth = 0.015
    position_damping = 0.9

    [settling]                      # see settling_time
    attitude_deg = 0.5
    position_m = 0.05

    [pulses]                        # on/off thrusters; keys of PulseModulator
    mode = "schmitt"
    min_on_time = 0.02

    [options.lp]                    # allocator options by allocator name
    backend = "highs"

    [[events]]
    kind = "stuck"                  # "off" or "stuck"
    thruster = "T3"
    time = 200.0
    delay = 1.0
    thrust = 0.02                   # stuck only

    [dispersions]                   # campaigns only; see Dispersions
    attitude_deg = 5.0
    random_failure = "off"
"""

from __future__ import annotations

import inspect
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.files import _number, _type_name, _unknown_keys, _vector3, load_config
from thrustalloc.sim.body import RigidBody, State, quat_from_axis_angle, unit_quaternion
from thrustalloc.sim.controller import Gains
from thrustalloc.sim.events import EVENT_KINDS, Event

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["Scenario", "Settling", "default_scenario", "load_scenario"]

FloatArray = NDArray[np.float64]

_TOP = (
    "name",
    "layout",
    "duration",
    "control_period",
    "dynamics_step",
    "allocators",
    "plant",
    "initial",
    "target",
    "controller",
    "settling",
    "pulses",
    "options",
    "events",
    "dispersions",
)
_PLANT = ("mass", "inertia", "com")
_INITIAL = ("position", "velocity", "attitude", "rate")
_TARGET = ("position", "attitude")
_GAINS = tuple(Gains.__dataclass_fields__)
_SETTLING = ("attitude_deg", "position_m")
_EVENT = ("kind", "thruster", "time", "delay", "thrust")
_AXIS_ANGLE = ("axis", "angle_deg")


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
        for name in _SETTLING:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < math.inf):
                raise ConfigError(f"settling {name}: expected a positive number, found {v!r}")
            object.__setattr__(self, name, float(v))


def _at_rest() -> State:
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
    initial: State = field(default_factory=_at_rest)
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
        object.__setattr__(
            self, "target_attitude", unit_quaternion(self.target_attitude, "target attitude")
        )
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
        object.__setattr__(self, "events", tuple(self.events))
        for ev in self.events:
            if not isinstance(ev, Event):
                raise ConfigError(f"events: expected Event objects, found {type(ev).__name__}")
            ev.index(self.layout)
            if ev.time > self.duration:
                raise ConfigError(
                    f"event {ev.kind!r} of {ev.thruster!r} at {ev.time:g} s: after the end "
                    f"of the run ({self.duration:g} s)"
                )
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
    """
    fields = {"layout": load_config("paper16"), "name": "paper16 slew"}
    fields.update(changes)
    return Scenario(**fields)


# ---------------------------------------------------------------------- files
def _table(v: object, where: str, keys: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{where}: expected a table, found {_type_name(v)} {v!r}")
    _unknown_keys(v, keys, where)
    return v


def _positive(v: object, where: str) -> float:
    x = _number(v, where)
    if x <= 0:
        raise ConfigError(f"{where}: must be > 0, found {x:g}")
    return x


def _attitude(v: object, where: str) -> FloatArray:
    if isinstance(v, Mapping):
        _unknown_keys(v, _AXIS_ANGLE, where)
        for key in _AXIS_ANGLE:
            if key not in v:
                raise ConfigError(f"{where}: missing field {key!r} (axis = [x, y, z], angle_deg)")
        axis = _vector3(v["axis"], f"{where}: axis")
        if not any(axis):
            raise ConfigError(f"{where}: axis: must not be [0, 0, 0]")
        angle = math.radians(_number(v["angle_deg"], f"{where}: angle_deg"))
        return quat_from_axis_angle(axis, angle)
    if not isinstance(v, list) or len(v) != 4:
        raise ConfigError(
            f"{where}: expected a unit quaternion [w, x, y, z] or a table "
            f"{{axis = [x, y, z], angle_deg = ...}}, found {_type_name(v)} {v!r}"
        )
    q = np.array([_number(x, f"{where}[{k}]") for k, x in enumerate(v)])
    return unit_quaternion(q, where)


def _inertia(v: object, where: str) -> Any:
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        return [_vector3(r, f"{where}[{k}]") for k, r in enumerate(v)]
    if isinstance(v, list) and len(v) == 3:
        return _vector3(v, where)
    raise ConfigError(
        f"{where}: expected 3 numbers (the diagonal, kg·m²) or a 3x3 list, "
        f"found {_type_name(v)} {v!r}"
    )


def _event(v: object, where: str) -> Event:
    t = _table(v, where, _EVENT)
    for key in ("kind", "thruster", "time"):
        if key not in t:
            raise ConfigError(f"{where}: missing field {key!r}")
    kind = t["kind"]
    if kind not in EVENT_KINDS:
        raise ConfigError(f"{where}: kind {kind!r}: unknown; use one of {', '.join(EVENT_KINDS)}")
    if kind == "stuck" and "thrust" not in t:
        raise ConfigError(f"{where}: missing field 'thrust' (N) of the stuck thruster")
    thruster = t["thruster"]
    if isinstance(thruster, bool) or not isinstance(thruster, (str, int)):
        raise ConfigError(
            f"{where}: thruster: expected a name or 0-based index, found "
            f"{_type_name(thruster)} {thruster!r}"
        )
    return Event(
        kind=kind,
        thruster=thruster,
        time=_number(t["time"], f"{where}: time"),
        delay=_number(t.get("delay", 0.0), f"{where}: delay"),
        thrust=_number(t.get("thrust", 0.0), f"{where}: thrust"),
    )


def check_pulses(pulses: Mapping[str, Any], layout: ThrusterConfig, period: float) -> None:
    """Build a pulse modulator from ``pulses`` once, to report bad options early.

    Raises
    ------
    ConfigError
        When ``thrustalloc.pulses`` is missing, or an option is unknown or invalid.
    """
    try:
        from thrustalloc.pulses import PulseModulator
    except ImportError:
        raise ConfigError(
            "pulses: this installation has no pulse modulator (thrustalloc.pulses)"
        ) from None
    valid = [
        p.name
        for p in inspect.signature(PulseModulator).parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    _unknown_keys(pulses, valid, "pulses")
    try:
        PulseModulator(layout.f_max, period, **pulses)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"pulses: {exc}") from None


def scenario_from_dict(data: object, base: Path | None = None) -> Scenario:
    """Validate a parsed scenario (the TOML schema as Python objects) and build it.

    ``base`` is the folder relative layout paths are resolved against.

    Raises
    ------
    ConfigError
        One line naming the table and key at fault.
    """
    top = _table(data, "scenario", _TOP)
    layout_ref = top.get("layout", "paper16")
    if not isinstance(layout_ref, str) or not layout_ref:
        raise ConfigError(f"layout: expected a built-in name or a file name, found {layout_ref!r}")
    from thrustalloc.files import BUILTIN_LAYOUTS

    relative = not Path(layout_ref).is_absolute()
    if layout_ref not in BUILTIN_LAYOUTS and base is not None and relative:
        layout_ref = str(base / layout_ref)
    layout = load_config(layout_ref)
    kw: dict[str, Any] = {"layout": layout}
    if "name" in top:
        if not isinstance(top["name"], str):
            raise ConfigError(f"name: expected text, found {_type_name(top['name'])}")
        kw["name"] = top["name"]
    for key in ("duration", "control_period", "dynamics_step"):
        if key in top:
            kw[key] = _positive(top[key], key)
    if "allocators" in top:
        names = top["allocators"]
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise ConfigError(
                f'allocators: expected a list of allocator names, e.g. ["lp", "qp"], found '
                f"{names!r}"
            )
        from thrustalloc.allocators import get_allocator_class

        try:
            for n in names:
                get_allocator_class(n)
        except Exception as exc:
            raise ConfigError(f"allocators: {exc}") from None
        kw["allocators"] = tuple(names)
    if "plant" in top:
        p = _table(top["plant"], "plant", _PLANT)
        body: dict[str, Any] = {}
        if "mass" in p:
            body["mass"] = _positive(p["mass"], "plant: mass")
        if "inertia" in p:
            body["inertia"] = _inertia(p["inertia"], "plant: inertia")
        if "com" in p:
            body["com"] = _vector3(p["com"], "plant: com")
        try:
            kw["body"] = RigidBody(**body)
        except ConfigError as exc:
            raise ConfigError(f"plant: {exc}") from None
    if "initial" in top:
        i = _table(top["initial"], "initial", _INITIAL)
        at = _at_rest()
        kw["initial"] = State(
            position=np.array(_vector3(i["position"], "initial: position"))
            if "position" in i
            else at.position,
            velocity=np.array(_vector3(i["velocity"], "initial: velocity"))
            if "velocity" in i
            else at.velocity,
            attitude=_attitude(i["attitude"], "initial: attitude")
            if "attitude" in i
            else at.attitude,
            rate=np.array(_vector3(i["rate"], "initial: rate")) if "rate" in i else at.rate,
        )
    if "target" in top:
        t = _table(top["target"], "target", _TARGET)
        if "attitude" in t:
            kw["target_attitude"] = _attitude(t["attitude"], "target: attitude")
        if "position" in t:
            kw["target_position"] = np.array(_vector3(t["position"], "target: position"))
    if "controller" in top:
        c = _table(top["controller"], "controller", _GAINS)
        kw["gains"] = Gains(**{k: _number(v, f"controller: {k}") for k, v in c.items()})
    if "settling" in top:
        s = _table(top["settling"], "settling", _SETTLING)
        kw["settling"] = Settling(**{k: _positive(v, f"settling: {k}") for k, v in s.items()})
    if "options" in top:
        o = top["options"]
        if not isinstance(o, Mapping) or not all(isinstance(v, Mapping) for v in o.values()):
            raise ConfigError(
                "options: expected tables of allocator options, e.g. [options.lp] "
                'backend = "highs"'
            )
        from thrustalloc.allocators import get_allocator_class

        for name, opts in o.items():
            try:
                valid = get_allocator_class(str(name)).option_names()
            except Exception as exc:
                raise ConfigError(f"options.{name}: {exc}") from None
            for key in opts:
                if key not in valid:
                    raise ConfigError(
                        f"options.{name}: unknown option {key!r}; its options are: "
                        f"{', '.join(valid) if valid else '(none)'}"
                    )
        kw["options"] = {str(k): dict(v) for k, v in o.items()}
    if "events" in top:
        evs = top["events"]
        if not isinstance(evs, list):
            raise ConfigError(
                f"events: expected a list of [[events]] tables, found {_type_name(evs)}"
            )
        kw["events"] = tuple(_event(e, f"events #{k + 1}") for k, e in enumerate(evs))
    if "pulses" in top:
        pulses = top["pulses"]
        if not isinstance(pulses, Mapping):
            raise ConfigError(f"pulses: expected a table, found {_type_name(pulses)}")
        check_pulses(pulses, layout, kw.get("control_period", 0.1))
        kw["pulses"] = dict(pulses)
    if "dispersions" in top:
        from thrustalloc.sim.campaign import dispersions_from_dict

        disp = top["dispersions"]
        if not isinstance(disp, Mapping):
            raise ConfigError(f"dispersions: expected a table, found {_type_name(disp)}")
        kw["dispersions"] = dispersions_from_dict(disp)
    try:
        return Scenario(**kw)
    except ConfigError as exc:
        raise ConfigError(f"scenario: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a TOML scenario file (see the module docstring for its keys).

    Raises
    ------
    ConfigError
        One line that starts with the file name and names the item at fault.
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such file")
    if p.is_dir():
        raise ConfigError(f"{p}: is a directory, expected a TOML scenario file")
    if p.suffix.lower() != ".toml":
        raise ConfigError(f"{p}: unknown scenario file type {p.suffix!r}; use .toml")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split())
        raise ConfigError(f"{p}: does not parse as TOML: {detail}") from None
    try:
        sc = scenario_from_dict(data, base=p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    if sc.name == "scenario":
        sc = sc.replace(name=p.stem)
    return sc

"""Scenario files: :func:`load_scenario` reads a :class:`~thrustalloc.sim.Scenario` from TOML.

Every key is optional except where noted (the defaults are those of
:func:`~thrustalloc.sim.default_scenario`), and unknown keys are errors. The file is
checked section by section, each by a small parser of its own, in a fixed order;
allocator names and options go through the one check of the allocators
(:mod:`thrustalloc.allocators.selection`) and give an ``OptionError``, everything else
a ``ConfigError``; each message starts with the file name::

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

    [controller]                    # see Gains (and the integral term below)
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

The plant sections, ``[orbit]``, ``[[disturbances]]``, ``[errors]``, ``[response]`` and
``[sensors]``, and the integral and feed-forward keys of ``[controller]``, are read by
:mod:`thrustalloc.sim.scenario_plant` (its docstring lists them with units and defaults).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc._input import MAX_SCENARIO_BYTES, parse_text, read_text
from thrustalloc.allocators.base import get_allocator_class
from thrustalloc.allocators.options import check_options
from thrustalloc.allocators.selection import allocator_names
from thrustalloc.errors import BackendNotFound, ConfigError, OptionError
from thrustalloc.files import BUILTIN_LAYOUTS, load_config
from thrustalloc.sim.attitude import quat_from_axis_angle, unit_quaternion
from thrustalloc.sim.body import RigidBody, State
from thrustalloc.sim.dispersions import dispersions_from_dict
from thrustalloc.sim.events import EVENT_KINDS, Event
from thrustalloc.sim.modulator import check_pulses
from thrustalloc.sim.scenario import Scenario, Settling, at_rest
from thrustalloc.sim.scenario_plant import PLANT_SECTIONS, controller_section
from thrustalloc.solvers import get_backend
from thrustalloc.validate import number, positive, table, type_name, unknown_keys, vector3

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["load_scenario", "scenario_from_dict"]

FloatArray = NDArray[np.float64]

#: What a section parser returns: fields of :class:`Scenario` by name.
Fields = dict[str, Any]

_PLANT = ("mass", "inertia", "com")
_INITIAL = ("position", "velocity", "attitude", "rate")
_TARGET = ("position", "attitude")
_SETTLING = ("attitude_deg", "position_m")
_EVENT = ("kind", "thruster", "time", "delay", "thrust")
_AXIS_ANGLE = ("axis", "angle_deg")


# ---------------------------------------------------------------------- values
def _attitude(v: object, where: str) -> FloatArray:
    if isinstance(v, Mapping):
        unknown_keys(v, _AXIS_ANGLE, where)
        for key in _AXIS_ANGLE:
            if key not in v:
                raise ConfigError(f"{where}: missing field {key!r} (axis = [x, y, z], angle_deg)")
        axis = vector3(v["axis"], f"{where}: axis")
        if not any(axis):
            raise ConfigError(f"{where}: axis: must not be [0, 0, 0]")
        big = max(abs(a) for a in axis)  # only the direction counts: no overflow, no underflow
        axis = [a / big for a in axis]
        angle = math.radians(number(v["angle_deg"], f"{where}: angle_deg"))
        return quat_from_axis_angle(axis, angle)
    if not isinstance(v, list) or len(v) != 4:
        raise ConfigError(
            f"{where}: expected a unit quaternion [w, x, y, z] or a table "
            f"{{axis = [x, y, z], angle_deg = ...}}, found {type_name(v)} {v!r}"
        )
    q = np.array([number(x, f"{where}[{k}]") for k, x in enumerate(v)])
    return unit_quaternion(q, where)


def _inertia(v: object, where: str) -> Any:
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        return [vector3(r, f"{where}[{k}]") for k, r in enumerate(v)]
    if isinstance(v, list) and len(v) == 3:
        return vector3(v, where)
    raise ConfigError(
        f"{where}: expected 3 numbers (the diagonal, kg·m²) or a 3x3 list, "
        f"found {type_name(v)} {v!r}"
    )


def _event(v: object, where: str) -> Event:
    t = table(v, where, _EVENT)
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
            f"{type_name(thruster)} {thruster!r}"
        )
    return Event(
        kind=kind,
        thruster=thruster,
        time=number(t["time"], f"{where}: time"),
        delay=number(t.get("delay", 0.0), f"{where}: delay"),
        thrust=number(t.get("thrust", 0.0), f"{where}: thrust"),
    )


def _layout(ref: object, base: Path | None) -> Fields:
    """The layout and, when it is a file, its path (an input of the scenario)."""
    if not isinstance(ref, str) or not ref:
        raise ConfigError(f"layout: expected a built-in name or a file name, found {ref!r}")
    if ref in BUILTIN_LAYOUTS:
        return {"layout": load_config(ref)}
    if base is not None and not Path(ref).is_absolute():
        ref = str(base / ref)
    return {"layout": load_config(ref), "sources": (str(Path(ref).resolve()),)}


# ---------------------------------------------------------------------- sections
# Each takes the value of its top-level key and the fields parsed so far (the layout
# first) and returns the fields it sets.
def _name(v: object, _: Fields) -> Fields:
    if not isinstance(v, str):
        raise ConfigError(f"name: expected text, found {type_name(v)}")
    return {"name": v}


def _seconds(key: str) -> Callable[[object, Fields], Fields]:
    def parse(v: object, _: Fields) -> Fields:
        return {key: positive(v, key)}

    return parse


def _allocators(v: object, _: Fields) -> Fields:
    if not isinstance(v, list) or not v or not all(isinstance(n, str) for n in v):
        raise ConfigError(
            f'allocators: expected a list of allocator names, e.g. ["lp", "qp"], found {v!r}'
        )
    return {"allocators": allocator_names(v, where="allocators")}


def _plant(v: object, _: Fields) -> Fields:
    p = table(v, "plant", _PLANT)
    body: dict[str, Any] = {}
    if "mass" in p:
        body["mass"] = positive(p["mass"], "plant: mass")
    if "inertia" in p:
        body["inertia"] = _inertia(p["inertia"], "plant: inertia")
    if "com" in p:
        body["com"] = vector3(p["com"], "plant: com")
    try:
        return {"body": RigidBody(**body)}
    except ConfigError as exc:
        raise ConfigError(f"plant: {exc}") from None


def _initial(v: object, _: Fields) -> Fields:
    i = table(v, "initial", _INITIAL)
    state = vars(at_rest()).copy()
    for key in ("position", "velocity", "rate"):
        if key in i:
            state[key] = np.array(vector3(i[key], f"initial: {key}"))
    if "attitude" in i:
        state["attitude"] = _attitude(i["attitude"], "initial: attitude")
    return {"initial": State(**state)}


def _target(v: object, _: Fields) -> Fields:
    t = table(v, "target", _TARGET)
    out: Fields = {}
    if "attitude" in t:
        out["target_attitude"] = _attitude(t["attitude"], "target: attitude")
    if "position" in t:
        out["target_position"] = np.array(vector3(t["position"], "target: position"))
    return out


def _settling(v: object, _: Fields) -> Fields:
    s = table(v, "settling", _SETTLING)
    return {"settling": Settling(**{k: positive(x, f"settling: {k}") for k, x in s.items()})}


def _options(v: object, _: Fields) -> Fields:
    if not isinstance(v, Mapping) or not all(isinstance(o, Mapping) for o in v.values()):
        raise ConfigError(
            'options: expected tables of allocator options, e.g. [options.lp] backend = "highs"'
        )
    for name, opts in v.items():
        where = f"options.{name}"
        (checked,) = allocator_names([str(name)], where=where)
        check_options(get_allocator_class(checked), opts, where=where)
        if "backend" in opts:  # the name checked here, so that the message names the file
            try:
                get_backend(str(opts["backend"]))
            except BackendNotFound as exc:
                raise BackendNotFound(f"{where}: backend: {exc}") from None
    return {"options": {str(k): dict(o) for k, o in v.items()}}


def _events(v: object, _: Fields) -> Fields:
    if not isinstance(v, list):
        raise ConfigError(f"events: expected a list of [[events]] tables, found {type_name(v)}")
    return {"events": tuple(_event(e, f"events #{k + 1}") for k, e in enumerate(v))}


def _pulses(v: object, fields: Fields) -> Fields:
    if not isinstance(v, Mapping):
        raise ConfigError(f"pulses: expected a table, found {type_name(v)}")
    check_pulses(v, fields["layout"], fields.get("control_period", 0.1))
    return {"pulses": dict(v)}


def _dispersions(v: object, _: Fields) -> Fields:
    if not isinstance(v, Mapping):
        raise ConfigError(f"dispersions: expected a table, found {type_name(v)}")
    return {"dispersions": dispersions_from_dict(v)}


#: The parser of each top-level key but ``layout``, in the order they are checked.
_SECTIONS: dict[str, Callable[[object, Fields], Fields]] = {
    "name": _name,
    "duration": _seconds("duration"),
    "control_period": _seconds("control_period"),
    "dynamics_step": _seconds("dynamics_step"),
    "allocators": _allocators,
    "plant": _plant,
    "initial": _initial,
    "target": _target,
    "controller": controller_section,
    "settling": _settling,
    "options": _options,
    "events": _events,
    "pulses": _pulses,
    "dispersions": _dispersions,
    **PLANT_SECTIONS,
}
#: Every top-level key: the layout, then those of the sections.
_TOP = ("layout", *_SECTIONS)


# ---------------------------------------------------------------------- entry points
def scenario_from_dict(data: object, base: Path | None = None) -> Scenario:
    """Validate a parsed scenario (the TOML schema as Python objects) and build it.

    Parameters
    ----------
    data : mapping
        The parsed file.
    base : Path, optional
        The folder relative layout paths are resolved against.

    Returns
    -------
    Scenario
        Named ``"scenario"`` unless the data names it.

    Raises
    ------
    ConfigError
        One line naming the table and key at fault.
    OptionError
        An unknown allocator, an allocator given twice, or an option an allocator
        does not have (``check_options``).

    Examples
    --------
    >>> sc = scenario_from_dict({"duration": 10.0, "options": {"lp": {"backend": "highs"}}})
    >>> sc.steps, dict(sc.options)
    (100, {'lp': {'backend': 'highs'}})
    """
    top = table(data, "scenario", _TOP)
    fields: Fields = _layout(top.get("layout", "paper16"), base)
    for key, parse in _SECTIONS.items():
        if key in top:
            fields.update(parse(top[key], fields))
    try:
        return Scenario(**fields)
    except ConfigError as exc:
        raise ConfigError(f"scenario: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a TOML scenario file (see the module docstring for its keys).

    Parameters
    ----------
    path : str or Path
        A ``.toml`` file.

    Returns
    -------
    Scenario
        Named after the file unless it gives a ``name``.

    Raises
    ------
    ConfigError
        One line that starts with the file name and names the item at fault.
    OptionError
        The same, for an allocator name or option (see ``scenario_from_dict``).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "short.toml").write_text("duration = 10.0")
    >>> load_scenario(folder / "short.toml").name
    'short'
    """
    p = Path(path)
    if p.suffix.lower() != ".toml":
        if not p.exists():
            raise ConfigError(f"{p}: no such file")
        raise ConfigError(f"{p}: unknown scenario file type {p.suffix!r}; use .toml")
    # a regular UTF-8 file within the size limit: a FIFO or a device is refused, not read
    text = read_text(p, "TOML scenario", ConfigError, MAX_SCENARIO_BYTES, allow_empty=True)
    data = parse_text(text, p, "TOML", ConfigError, tomllib.loads)
    try:
        sc = scenario_from_dict(data, base=p.parent)
    except (ConfigError, OptionError, BackendNotFound) as exc:
        raise type(exc)(f"{p}: {exc}") from None
    sources = (str(p.resolve()), *sc.sources)
    return sc.replace(name=p.stem if sc.name == "scenario" else sc.name, sources=sources)

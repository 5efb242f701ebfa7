"""The plant sections of a scenario file: orbit, disturbances, thrusters, sensors, controller.

Read by :func:`~thrustalloc.sim.load_scenario` with the other sections (the table of
section parsers is :mod:`thrustalloc.sim.scenario_file`'s; these are its entries for the
plant models of ``thrustalloc.sim.plant``). Every section and key is optional; a
missing section is an ideal part (free space, exact thrusters, perfect sensors, PD
control), so a file without them flies as it always has. Units are SI::

    [orbit]                         # default none: free space, inertial position
    radius = 6778137.0              # m (default: 400 km above the Earth's equator)
    mu = 3.986004418e14             # m³/s² (default: the Earth's)
    model = "cw"                    # "cw" (Clohessy-Wiltshire, default) or "nonlinear"
    # mean_motion = 0.0011          # rad/s, instead of radius: R = (mu / n²)^(1/3)

    [[disturbances]]                # any number, in any order
    kind = "torque"                 # constant, body frame
    torque = [0.0, 0.0, 2e-5]       # N·m
    [[disturbances]]
    kind = "force"                  # constant, on the centre of mass
    force = [1e-4, 0.0, 0.0]        # N
    frame = "translation"           # Hill frame with an orbit, else inertial; or "body"
    [[disturbances]]
    kind = "gravity_gradient"       # of the [orbit] (which it needs)

    [errors]                        # the paper's execution errors, drawn per firing
    sigma = 0.0                     # N, additive
    relative = 0.0                  # proportional, a fraction (0.01 = 1 %)
    angle = 0.0                     # rad, misalignment cone (at most pi/2)
    seed = 0

    [response]                      # the valves
    rise_time = 0.0                 # s, first-order time constant
    fall_time = 0.0                 # s
    min_impulse_bit = 0.0           # N·s, smallest impulse a shut valve opens for

    [sensors]                       # white noise standard deviations, per axis
    attitude = 0.0                  # rad
    rate = 0.0                      # rad/s
    position = 0.0                  # m
    velocity = 0.0                  # m/s
    seed = 0

    [controller]                    # the keys of Gains, and:
    attitude_rate = 0.0             # rad/s, integral action (a third pole; 0: PD)
    position_rate = 0.0             # rad/s
    attitude_window_deg = 10.0      # integrate while the error is below, degrees
    position_window_m = 1.0         # m
    feedforward = false             # cancel the modelled orbit and disturbances

With an ``[orbit]``, ``[initial]`` and ``[target]`` positions and velocities are relative
to the orbit's reference point, in its Hill frame (x radial, y along-track, z normal).
A campaign gives each run its own error and noise streams
(:func:`~thrustalloc.sim.dispersions.run_seed`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from thrustalloc.errors import ConfigError
from thrustalloc.sim.controller import Gains, Integral
from thrustalloc.sim.plant import (
    MU_EARTH,
    ConstantForce,
    ConstantTorque,
    ExecutionErrors,
    GravityGradient,
    HillFrame,
    SensorNoise,
    ThrusterResponse,
)
from thrustalloc.sim.plant.disturbances import FORCE_FRAMES
from thrustalloc.sim.plant.hill import DEFAULT_RADIUS, HILL_MODELS
from thrustalloc.validate import (
    boolean,
    choice,
    integer,
    non_negative,
    number,
    positive,
    table,
    type_name,
    vector3,
)

__all__ = ["PLANT_SECTIONS", "controller_section"]

#: What a section parser returns: fields of :class:`~thrustalloc.sim.Scenario` by name.
Fields = dict[str, Any]

#: Kinds of ``[[disturbances]]`` and the keys each takes.
DISTURBANCE_KINDS = {
    "torque": ("kind", "torque"),
    "force": ("kind", "force", "frame"),
    "gravity_gradient": ("kind",),
}
_ORBIT = ("radius", "mu", "model", "mean_motion")
_ERRORS = ("sigma", "relative", "angle", "seed")
_RESPONSE = ("rise_time", "fall_time", "min_impulse_bit")
_SENSORS = ("attitude", "rate", "position", "velocity", "seed")
_GAINS = tuple(Gains.__dataclass_fields__)
_INTEGRAL = tuple(Integral.__dataclass_fields__)


def _orbit(v: object, _: Fields) -> Fields:
    o = table(v, "orbit", _ORBIT)
    if "radius" in o and "mean_motion" in o:
        raise ConfigError(
            "orbit: give radius or mean_motion, not both (the mean motion sets the radius, "
            "R = (mu / n²)^(1/3))"
        )
    mu = positive(o["mu"], "orbit: mu") if "mu" in o else MU_EARTH
    model = choice(o.get("model", "cw"), "orbit: model", HILL_MODELS)
    if "mean_motion" in o:
        n = positive(o["mean_motion"], "orbit: mean_motion")
        return {"orbit": HillFrame.from_mean_motion(n, mu=mu, model=model)}
    radius = positive(o["radius"], "orbit: radius") if "radius" in o else DEFAULT_RADIUS
    return {"orbit": HillFrame(radius=radius, mu=mu, model=model)}  # type: ignore[arg-type]


def _disturbance(v: object, where: str, orbit: HillFrame | None) -> Any:
    if not isinstance(v, Mapping) or "kind" not in v:
        raise ConfigError(
            f"{where}: expected a table with a kind ({', '.join(DISTURBANCE_KINDS)}), "
            f"found {type_name(v)} {v!r}"
        )
    kind = choice(v["kind"], f"{where}: kind", tuple(DISTURBANCE_KINDS))
    t = table(v, f"{where} ({kind})", DISTURBANCE_KINDS[kind])
    if kind == "gravity_gradient":
        if orbit is None:
            raise ConfigError(
                f"{where}: kind 'gravity_gradient' needs the orbit; add an [orbit] table"
            )
        return GravityGradient(orbit)
    if kind not in t:
        raise ConfigError(f"{where}: missing field {kind!r} ([x, y, z], {_UNIT[kind]})")
    vec = vector3(t[kind], f"{where}: {kind}")
    if kind == "torque":
        return ConstantTorque(vec)
    frame = choice(t.get("frame", "translation"), f"{where}: frame", FORCE_FRAMES)
    return ConstantForce(vec, frame)  # type: ignore[arg-type]


_UNIT = {"torque": "N·m, body frame", "force": "N"}


def _disturbances(v: object, fields: Fields) -> Fields:
    if not isinstance(v, list):
        raise ConfigError(
            f"disturbances: expected a list of [[disturbances]] tables, found {type_name(v)}"
        )
    orbit = fields.get("orbit")
    items = [_disturbance(d, f"disturbances #{k + 1}", orbit) for k, d in enumerate(v)]
    if sum(isinstance(d, GravityGradient) for d in items) > 1:
        raise ConfigError("disturbances: give kind 'gravity_gradient' at most once")
    return {"disturbances": tuple(items)}


def _sizes(v: object, section: str, keys: tuple[str, ...]) -> dict[str, Any]:
    """A table of sizes >= 0 and an optional integer ``seed``, checked key by key."""
    t = table(v, section, keys)
    out: dict[str, Any] = {}
    for key, x in t.items():
        where = f"{section}: {key}"
        out[key] = integer(x, where) if key == "seed" else non_negative(x, where)
    return out


def _errors(v: object, _: Fields) -> Fields:
    e = _sizes(v, "errors", _ERRORS)
    if e.get("angle", 0.0) > 1.5707963267948966:
        raise ConfigError(f"errors: angle: at most pi/2 rad (1.5708), found {e['angle']:g}")
    return {"errors": ExecutionErrors(**e)}


def _response(v: object, _: Fields) -> Fields:
    return {"response": ThrusterResponse(**_sizes(v, "response", _RESPONSE))}


def _sensors(v: object, _: Fields) -> Fields:
    return {"sensors": SensorNoise(**_sizes(v, "sensors", _SENSORS))}


def controller_section(v: object, _: Fields) -> Fields:
    """The ``[controller]`` table: :class:`Gains`, :class:`Integral` and ``feedforward``.

    Parameters
    ----------
    v : object
        The parsed table.
    _ : dict
        The fields parsed so far (unused).

    Returns
    -------
    dict
        ``gains``, and ``integral`` and ``feedforward`` when the table gives them.

    Raises
    ------
    ConfigError
        An unknown key or a bad value, naming ``controller`` and the key.

    Examples
    --------
    >>> f = controller_section({"attitude_rate": 0.02, "feedforward": True}, {})
    >>> f["integral"].attitude_rate, f["feedforward"]
    (0.02, True)
    """
    c = table(v, "controller", (*_GAINS, *_INTEGRAL, "feedforward"))
    gains = {k: number(x, f"controller: {k}") for k, x in c.items() if k in _GAINS}
    out: Fields = {"gains": Gains(**gains)}
    integral = {k: non_negative(x, f"controller: {k}") for k, x in c.items() if k in _INTEGRAL}
    if integral:
        out["integral"] = Integral(**integral)
    if "feedforward" in c:
        out["feedforward"] = boolean(c["feedforward"], "controller: feedforward")
    return out


#: The parser of each plant section, in the order they are checked (orbit first: the
#: gravity gradient takes it).
PLANT_SECTIONS: dict[str, Callable[[object, Fields], Fields]] = {
    "orbit": _orbit,
    "disturbances": _disturbances,
    "errors": _errors,
    "response": _response,
    "sensors": _sensors,
}

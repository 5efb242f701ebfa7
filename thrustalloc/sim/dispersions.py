"""Dispersions of a campaign, and the dispersed copy of a scenario each run flies.

Each run ``i`` of a campaign with seed ``S`` draws its dispersions from its own random
stream, ``numpy.random.default_rng(SeedSequence(S, spawn_key=(i,)))`` (:func:`run_rng`),
in a fixed order, so a run's result depends only on ``S`` and ``i``: not on the
scheduler, the number of workers or the chunking (:func:`dispersed_scenario`).

Dispersions (each 0 switches it off):


- initial attitude: a rotation about a random axis by an angle drawn from
  ``N(0, attitude_deg)``; initial rate: each body axis from ``N(0, rate_deg_s)``;
- thruster misalignment: each direction tilted about a random perpendicular axis by an
  angle drawn from ``N(0, misalignment_deg)`` (the allocator keeps the nominal layout);
- thrust scale: each thruster's true thrust is its command times ``1 + N(0,
  thrust_scale)``;
- centre of mass: each axis offset from the layout's ``com`` by ``N(0, com_offset_m)``;
- failure times: each event of the scenario moves by ``U(-event_time_s, event_time_s)``
  (kept within the run);
- a random failure (``random_failure = "off"`` or ``"stuck"``): one thruster drawn at
  random fails at a time drawn from ``U(failure_window)`` and is detected
  ``failure_delay`` s later; a stuck one at a thrust drawn from ``U(0, f_max)``.

A scenario's execution errors and sensor noise (``thrustalloc.sim.plant``) keep their
sizes; each run draws them from streams of its own, seeded :func:`run_seed` of the
model's seed, the campaign seed and the run index.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.numeric import number
from thrustalloc.sim.attitude import quat_from_axis_angle, quat_mul
from thrustalloc.sim.body import RigidBody, State
from thrustalloc.sim.events import EVENT_KINDS, Event
from thrustalloc.sim.scenario import Scenario
from thrustalloc.validate import unknown_keys

__all__ = ["Dispersions", "dispersed_scenario", "dispersions_from_dict", "run_rng", "run_seed"]

FloatArray = NDArray[np.float64]


#: Largest value of each dispersion (1 sigma): angles within half a turn, a thrust
#: scale error of 100 % (thrust never negative), and the scenario's magnitude limit.
_LIMITS = {
    "attitude_deg": 180.0,
    "misalignment_deg": 90.0,
    "thrust_scale": 1.0,
    "rate_deg_s": 1e6,
    "com_offset_m": 1e3,
}
_WHY = {
    "attitude_deg": "an attitude offset beyond 180° is one of less",
    "misalignment_deg": "a thruster tilted beyond 90° points backwards",
    "thrust_scale": "give the 1-sigma thrust error as a fraction (0.02 for 2 %)",
    "rate_deg_s": "give the rate in degrees per second",
    "com_offset_m": "give the offset in metres",
}


@dataclass(frozen=True)
class Dispersions:
    """Standard deviations (or half-widths) of the dispersions of a campaign.

    See the module docstring for how each is drawn. The defaults are those of a
    typical small-spacecraft campaign: 5° and 0.05°/s initial attitude and rate, 0.5°
    thruster misalignment, 2 % thrust scale, 5 mm centre-of-mass offset, no failures.

    Examples
    --------
    >>> from thrustalloc.sim import Dispersions
    >>> d = Dispersions(attitude_deg=2.0)
    >>> d.attitude_deg, d.thrust_scale, d.random_failure
    (2.0, 0.02, None)
    """

    attitude_deg: float = 5.0
    rate_deg_s: float = 0.05
    misalignment_deg: float = 0.5
    thrust_scale: float = 0.02
    com_offset_m: float = 0.005
    event_time_s: float = 0.0
    random_failure: str | None = None
    failure_window: tuple[float, float] | None = None
    failure_delay: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "attitude_deg",
            "rate_deg_s",
            "misalignment_deg",
            "thrust_scale",
            "com_offset_m",
            "event_time_s",
            "failure_delay",
        ):
            v = getattr(self, name)
            x = number(v, f"dispersions {name}", ConfigError, allow_inf=True, allow_nan=True)
            if not 0 <= x < math.inf:
                raise ConfigError(f"dispersions {name}: expected a number >= 0, found {v!r}")
            object.__setattr__(self, name, x)
        for name, limit in _LIMITS.items():
            if getattr(self, name) > limit:
                raise ConfigError(
                    f"dispersions {name}: {getattr(self, name):g} is above the limit of "
                    f"{limit:g}; {_WHY[name]}"
                )
        if self.random_failure is not None and self.random_failure not in EVENT_KINDS:
            raise ConfigError(
                f"dispersions random_failure {self.random_failure!r}: use one of "
                f"{', '.join(EVENT_KINDS)}, or leave it out for none"
            )
        if self.failure_window is not None:
            w = self.failure_window
            ok = (
                isinstance(w, (list, tuple))
                and len(w) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w)
                and 0 <= w[0] <= w[1] < math.inf
            )
            if not ok:
                raise ConfigError(
                    f"dispersions failure_window {w!r}: expected [start, end] in s, "
                    "0 <= start <= end"
                )
            object.__setattr__(self, "failure_window", (float(w[0]), float(w[1])))


def _tilt(d: FloatArray, angle: float, rng: np.random.Generator) -> FloatArray:
    """Unit vector ``d`` tilted by ``angle`` (rad) about a random perpendicular axis."""
    a = np.cross(d, rng.normal(size=3))
    norm = np.linalg.norm(a)
    if norm < 1e-12 or angle == 0:
        return d
    a /= norm
    # Rodrigues: a is perpendicular to d
    out = d * math.cos(angle) + np.cross(a, d) * math.sin(angle)
    return out / np.linalg.norm(out)


def run_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of run ``index`` of a campaign seeded ``seed``.

    Examples
    --------
    >>> float(run_rng(0, 3).uniform()) == float(run_rng(0, 3).uniform())
    True
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def run_seed(base: int, seed: int, index: int) -> int:
    """The seed of a model's random stream in run ``index`` of a campaign seeded ``seed``.

    ``base`` is the model's own seed (``ExecutionErrors.seed``, ``SensorNoise.seed``),
    so that two models of one run, and one model in two runs, draw different streams.

    Examples
    --------
    >>> run_seed(0, 0, 1) == run_seed(0, 0, 1) != run_seed(0, 0, 2)
    True
    """
    return int(np.random.SeedSequence([base, seed, index]).generate_state(1)[0])


def dispersed_scenario(
    scenario: Scenario, dispersions: Dispersions, seed: int, index: int
) -> tuple[Scenario, dict[str, Any]]:
    """Run ``index`` of a campaign: the scenario with its draws, and what was drawn.

    Returns
    -------
    Scenario, dict
        The dispersed scenario, and the draws as plain values (initial attitude offset
        in degrees, rate norm, largest misalignment, thrust scale range, centre-of-mass
        offset, failure).
    """
    d = dispersions
    rng = run_rng(seed, index)
    cfg = scenario.layout
    # the order of draws is fixed: every quantity is drawn, even when its sigma is 0
    axis = rng.normal(size=3)
    angle = math.radians(d.attitude_deg) * rng.normal()
    rate = math.radians(d.rate_deg_s) * rng.normal(size=3)
    tilts = math.radians(d.misalignment_deg) * rng.normal(size=cfg.n)
    scale = 1.0 + d.thrust_scale * rng.normal(size=cfg.n)
    com = d.com_offset_m * rng.normal(size=3)
    shifts = rng.uniform(-1, 1, size=len(scenario.events)) * d.event_time_s
    fail_index = int(rng.integers(cfg.n))
    fail_u, stuck_u = rng.uniform(), rng.uniform()

    q0 = quat_mul(scenario.initial.attitude, quat_from_axis_angle(axis, angle))
    q0 /= np.linalg.norm(q0)
    initial = State(
        scenario.initial.position.copy(),
        scenario.initial.velocity.copy(),
        q0,
        scenario.initial.rate + rate,
    )
    base = scenario.thrusters or cfg
    dirs = np.array([_tilt(base.directions[i], tilts[i], rng) for i in range(cfg.n)])
    thrusters = ThrusterConfig(
        names=base.names,
        positions=base.positions,
        directions=dirs,
        f_max=base.f_max,
        f_min=base.f_min,
        com=base.com,
    )
    true_com = (scenario.body.com if scenario.body.com is not None else cfg.com) + com
    body = RigidBody(scenario.body.mass, scenario.body.inertia, true_com)
    events = [
        replace(ev, time=min(max(ev.time + s, 0.0), scenario.duration))
        for ev, s in zip(scenario.events, shifts)
    ]
    failure = None
    if d.random_failure is not None:
        lo, hi = d.failure_window or (0.0, scenario.duration)
        hi = min(hi, scenario.duration)
        t = lo + (hi - lo) * fail_u
        thrust = float(
            cfg.f_min[fail_index] + (cfg.f_max[fail_index] - cfg.f_min[fail_index]) * stuck_u
        )
        ev = Event(
            d.random_failure,
            fail_index,
            t,
            d.failure_delay,
            thrust if d.random_failure == "stuck" else 0.0,
        )
        events.append(ev)
        failure = f"{cfg.names[fail_index]} {d.random_failure} at {t:.1f} s"
    total_scale = scale if scenario.thrust_scale is None else scale * scenario.thrust_scale
    models = {
        key: replace(model, seed=run_seed(model.seed, seed, index))
        for key, model in (("errors", scenario.errors), ("sensors", scenario.sensors))
        if model is not None
    }
    out = scenario.replace(
        initial=initial,
        thrusters=thrusters,
        thrust_scale=np.maximum(total_scale, 0.0),
        body=body,
        events=tuple(events),
        name=f"{scenario.name} #{index}",
        **models,
    )
    draws = {
        "initial_attitude_offset_deg": abs(math.degrees(angle)),
        "initial_rate_deg_s": math.degrees(float(np.linalg.norm(rate))),
        "max_misalignment_deg": math.degrees(float(np.abs(tilts).max())) if cfg.n else 0.0,
        "thrust_scale_min": float(scale.min()),
        "thrust_scale_max": float(scale.max()),
        "com_offset_m": float(np.linalg.norm(com)),
        "failure": failure,
    }
    return out, draws


def dispersions_from_dict(data: Mapping[str, Any], where: str = "dispersions") -> Dispersions:
    """Dispersions from a ``[dispersions]`` table of a scenario file.

    Parameters
    ----------
    data : mapping
        The parsed table.
    where : str
        Start of the message.

    Returns
    -------
    Dispersions

    Raises
    ------
    ConfigError
        For an unknown key or a bad value.

    Examples
    --------
    >>> dispersions_from_dict({"attitude_deg": 2, "random_failure": "off"}).attitude_deg
    2.0
    """
    valid = tuple(asdict(Dispersions()))
    unknown_keys(data, valid, where)
    try:
        return Dispersions(**data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {str(exc).removeprefix('dispersions ')}") from None

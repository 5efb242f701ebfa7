"""The limits a scenario is held to before any run, and the checks that apply them.

Sizes are bounded so that a run cannot exhaust memory or time unseen: control period
and dynamics step at least ``MIN_TIME_STEP``, at most ``MAX_CONTROL_STEPS``
control steps and ``MAX_DYNAMICS_STEPS`` RK4 steps, a record of at most
``MAX_RECORD_BYTES``; each loop's bandwidth at most the Nyquist frequency
``pi / control_period`` and its damping ratio at most ``MAX_DAMPING``; the numbers
of the body, the initial state, the target and the thrust scale at most
``MAX_MAGNITUDE`` (mass and principal inertias at least its inverse).
:class:`~thrustalloc.sim.scenario.Scenario` calls these checks when it is built.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.errors import ConfigError
from thrustalloc.numeric import number, real_array
from thrustalloc.sim.body import RigidBody, State
from thrustalloc.sim.controller import Gains

__all__ = [
    "MAX_CONTROL_STEPS",
    "MAX_DAMPING",
    "MAX_DYNAMICS_STEPS",
    "MAX_MAGNITUDE",
    "MAX_RECORD_BYTES",
    "MIN_TIME_STEP",
    "check_gains",
    "check_magnitudes",
    "check_sizes",
    "check_timing",
]

#: Shortest control period and dynamics step, s.
MIN_TIME_STEP = 1e-6
#: Most control steps in one run (``duration / control_period``): 27.8 h at 10 Hz.
MAX_CONTROL_STEPS = 1_000_000
#: Most RK4 steps in one run (control steps times steps per period; a compiled step
#: takes about 0.3 µs, so a run at the limit integrates for about half a minute).
MAX_DYNAMICS_STEPS = 100_000_000
#: Largest record of one run (states, wrenches, thrusts, impulses, on-times), bytes.
MAX_RECORD_BYTES = 1024**3
#: Largest damping ratio of a controller loop.
MAX_DAMPING = 1000.0
#: Largest magnitude of a number of the plant, the initial state and the target (mass,
#: inertia, centre of mass, positions, speeds, rates, thrust scale), in SI units, and
#: the inverse of the smallest mass and principal inertia: no product a run forms of
#: them overflows.
MAX_MAGNITUDE = 1e100


def _seconds(v: object, what: str) -> float:
    """``v`` as a positive finite number of seconds, or a :class:`ConfigError`."""
    x = number(v, f"{what} (s)", ConfigError)
    if not x > 0:
        raise ConfigError(f"{what}: expected a positive number of seconds, found {v!r}")
    return x


def check_timing(
    duration: object, control_period: object, dynamics_step: object
) -> tuple[float, float, float]:
    """Duration and periods as floats: positive, the step within the period, whole periods.

    Raises
    ------
    ConfigError
        For a value that is not a positive number of seconds, a step below
        ``MIN_TIME_STEP``, a dynamics step longer than the control period, more than
        ``MAX_CONTROL_STEPS`` control steps, or a duration that is not a whole
        number of control periods.

    Examples
    --------
    >>> check_timing(600, 0.1, 0.001)
    (600.0, 0.1, 0.001)
    """
    duration = _seconds(duration, "duration")
    period = _seconds(control_period, "control_period")
    step = _seconds(dynamics_step, "dynamics_step")
    for what, v in (("control_period", period), ("dynamics_step", step)):
        if v < MIN_TIME_STEP:
            raise ConfigError(
                f"{what} {v:g} s: shorter than the limit of {MIN_TIME_STEP:g} s "
                "(MIN_TIME_STEP); use a longer step"
            )
    if step > period:
        raise ConfigError(
            f"dynamics_step {step:g} s: must not exceed the control period {period:g} s"
        )
    steps = duration / period
    if steps > MAX_CONTROL_STEPS + 0.5:
        raise ConfigError(
            f"duration {duration:g} s: {steps:.3g} control steps of "
            f"{period:g} s, above the limit of {MAX_CONTROL_STEPS:,} per run "
            "(MAX_CONTROL_STEPS); shorten the run or lengthen control_period"
        )
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        raise ConfigError(
            f"duration {duration:g} s: not a whole number of control periods of "
            f"{period:g} s; use e.g. {round(steps) * period:g}"
        )
    return duration, period, step


def check_sizes(
    steps: int, duration: float, control_period: float, dynamics_step: float, n: int
) -> None:
    """RK4 steps and record bytes of ``steps`` control steps of ``n`` thrusters in limits.

    Raises
    ------
    ConfigError
        For more than ``MAX_DYNAMICS_STEPS`` RK4 steps or a record larger than
        ``MAX_RECORD_BYTES``.

    Examples
    --------
    >>> check_sizes(6000, 600.0, 0.1, 0.001, 16)  # the default manoeuvre: within limits
    """
    per_period = math.ceil(control_period / dynamics_step * (1 - 1e-12))
    if steps * per_period > MAX_DYNAMICS_STEPS:
        raise ConfigError(
            f"dynamics_step {dynamics_step:g} s: {steps:,} control steps of "
            f"{per_period:,} RK4 steps each is {steps * per_period:.3g} steps, above the "
            f"limit of {MAX_DYNAMICS_STEPS:,} per run (MAX_DYNAMICS_STEPS); use a "
            "longer dynamics_step or a shorter run"
        )
    # states (13), wrench (6), thrusts, impulse, on-times (n each), status, time
    per_step = 8 * (13 + 6 + 3 * n + 2)
    if steps * per_step > MAX_RECORD_BYTES:
        raise ConfigError(
            f"duration {duration:g} s: the record of {steps:,} control steps of "
            f"{n} thrusters takes {steps * per_step / 1024**3:.3g} GiB, above the limit of "
            f"{MAX_RECORD_BYTES / 1024**3:g} GiB (MAX_RECORD_BYTES); shorten the run "
            "or lengthen control_period"
        )


def check_gains(gains: object, control_period: float) -> None:
    """Each loop of ``gains`` no faster than the sampling allows and not absurdly damped.

    Raises
    ------
    ConfigError
        For something other than :class:`~thrustalloc.sim.Gains`, a bandwidth above
        the Nyquist frequency ``pi / control_period`` or a damping ratio above
        ``MAX_DAMPING``.

    Examples
    --------
    >>> check_gains(Gains(), 0.1)  # the default gains at 10 Hz: within limits
    """
    if not isinstance(gains, Gains):
        raise ConfigError(f"gains: expected Gains, found {type(gains).__name__}")
    nyquist = math.pi / control_period
    for loop in ("attitude", "position"):
        w = getattr(gains, f"{loop}_bandwidth")
        if w > nyquist:
            raise ConfigError(
                f"controller: {loop}_bandwidth {w:g} rad/s is above the Nyquist "
                f"frequency pi / control_period = {nyquist:.4g} rad/s, the fastest "
                "loop a controller sampled every period can have; lower it"
            )
        z = getattr(gains, f"{loop}_damping")
        if z > MAX_DAMPING:
            raise ConfigError(
                f"controller: {loop}_damping {z:g} is above the limit of "
                f"{MAX_DAMPING:g} (MAX_DAMPING); lower it"
            )


def check_magnitudes(
    body: RigidBody, initial: State, target_position: ArrayLike, thrust_scale: ArrayLike | None
) -> None:
    """The numbers of the body, initial state, target and thrust scale within limits.

    Raises
    ------
    ConfigError
        For a number above ``MAX_MAGNITUDE``, or a mass or principal inertia below
        its inverse.

    Examples
    --------
    >>> from thrustalloc.sim.scenario import at_rest
    >>> check_magnitudes(RigidBody(), at_rest(), [5.0, 0.0, 0.0], None)
    """
    values: list[tuple[str, Sequence[float] | np.ndarray]] = [
        ("plant: mass", [body.mass]),
        ("plant: inertia", np.asarray(body.inertia).ravel()),
        ("plant: com", [] if body.com is None else np.asarray(body.com)),
        *(
            (f"initial {w}", np.asarray(getattr(initial, w)))
            for w in ("position", "velocity", "rate")
        ),
        ("target position", real_array(target_position, "target position", ConfigError)),
        ("thrust_scale", [] if thrust_scale is None else real_array(thrust_scale, "thrust_scale")),
    ]
    for what, v in values:
        big = float(np.max(np.abs(v))) if len(v) else 0.0
        if big > MAX_MAGNITUDE:
            raise ConfigError(
                f"{what}: {big:g} is above the limit of {MAX_MAGNITUDE:g} (MAX_MAGNITUDE) "
                "in SI units; check the units"
            )
    small = min(body.mass, float(np.linalg.eigvalsh(body.inertia).min()))
    if small < 1 / MAX_MAGNITUDE:
        raise ConfigError(
            f"plant: mass or principal inertia {small:g} is below the limit of "
            f"{1 / MAX_MAGNITUDE:g} (1 / MAX_MAGNITUDE) in SI units; check the units"
        )

"""The pulse modulator of a scenario: checked once (:func:`check_pulses`), then built.

A scenario's ``pulses`` are the keyword options of
:class:`thrustalloc.pulses.PulseModulator` (besides ``f_max`` and ``period``); a file,
the command line and :func:`~thrustalloc.sim.run` all go through :func:`check_pulses`
so a bad option is reported before any step is flown.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.validate import unknown_keys

if TYPE_CHECKING:
    from thrustalloc.sim.scenario import Scenario

__all__ = ["check_pulses", "make_modulator"]


def check_pulses(pulses: Mapping[str, Any], layout: ThrusterConfig, period: float) -> None:
    """Build a pulse modulator from ``pulses`` once, to report bad options early.

    Parameters
    ----------
    pulses : mapping
        Keyword options of ``PulseModulator``.
    layout : ThrusterConfig
        Gives each thruster's ``f_max``.
    period : float
        Control period, s.

    Raises
    ------
    ConfigError
        When ``thrustalloc.pulses`` is missing, or an option is unknown or invalid, or
        ``off_pulsing`` is on (the loop gives the modulator thrusts, not the changes from
        full thrust off-pulsing takes).

    Examples
    --------
    >>> from thrustalloc import load_config
    >>> check_pulses({"mode": "schmitt", "min_on_time": 0.02}, load_config("paper16"), 0.1)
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
    unknown_keys(pulses, valid, "pulses")
    if pulses.get("off_pulsing"):
        raise ConfigError(
            "pulses: off_pulsing = true takes changes from full thrust, but the loop gives "
            "the modulator the allocator's thrusts; remove off_pulsing"
        )
    try:
        PulseModulator(layout.f_max, period, **pulses)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"pulses: {exc}") from None


def make_modulator(scenario: Scenario) -> Any:
    """The pulse modulator of ``scenario`` (whose ``pulses`` are not None), checked.

    Raises
    ------
    ConfigError
        As :func:`check_pulses`.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario
    >>> sc = default_scenario(pulses={"mode": "remainder", "min_on_time": 0.02})
    >>> type(make_modulator(sc)).__name__
    'PulseModulator'
    """
    if scenario.pulses is None:
        raise ConfigError("pulses: the scenario has none (continuous thrust)")
    check_pulses(scenario.pulses, scenario.layout, scenario.control_period)
    from thrustalloc.pulses import PulseModulator

    return PulseModulator(scenario.layout.f_max, scenario.control_period, **scenario.pulses)

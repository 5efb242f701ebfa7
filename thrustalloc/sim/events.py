"""Thruster failures during a run: failed off or stuck on, detected after a delay.

The plant sees a failure at its ``time``: from then on the thruster gives 0 N (off) or
its stuck thrust (stuck), whatever it is commanded. The allocator is told only at
``time + delay``, through ``set_limits``: ``f_min = f_max = 0`` for a thruster off and
``f_min = f_max = thrust`` for one stuck on. Until then it keeps commanding the
thruster as if it worked.
"""

from __future__ import annotations

from dataclasses import dataclass

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.numeric import number

__all__ = ["EVENT_KINDS", "Event"]

#: The kinds of event.
EVENT_KINDS = ("off", "stuck")


@dataclass(frozen=True)
class Event:
    """One thruster failure.

    Attributes
    ----------
    kind : {"off", "stuck"}
        Failed off (0 N) or stuck on at ``thrust``.
    thruster : str or int
        Thruster name or 0-based index.
    time : float
        When it fails, s from the start of the run.
    delay : float
        Detection delay, s: the allocator is told at ``time + delay``.
    thrust : float
        Stuck thrust, N (stuck only; 0 for off).

    Examples
    --------
    >>> from thrustalloc.sim import Event
    >>> Event("stuck", "T3", time=10.0, thrust=0.02)
    Event(kind='stuck', thruster='T3', time=10.0, delay=0.0, thrust=0.02)
    """

    kind: str
    thruster: str | int
    time: float
    delay: float = 0.0
    thrust: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ConfigError(
                f"event kind {self.kind!r}: unknown; use one of {', '.join(EVENT_KINDS)}"
            )
        for name in ("time", "delay", "thrust"):
            object.__setattr__(self, name, number(getattr(self, name), f"event {name}"))
        if self.time < 0 or self.delay < 0:
            raise ConfigError(
                f"event at {self.time:g} s with delay {self.delay:g} s: time and delay "
                "must be >= 0"
            )
        if self.kind == "off" and self.thrust != 0:
            raise ConfigError(
                f"event 'off' of {self.thruster!r}: a thruster failed off gives 0 N; "
                "give thrust only for kind 'stuck'"
            )

    def index(self, config: ThrusterConfig) -> int:
        """The thruster's 0-based index in ``config``, checking the stuck thrust.

        Raises
        ------
        ConfigError
            For an unknown thruster, or a stuck thrust outside its [f_min, f_max].
        """
        try:
            i = int(config.index([self.thruster])[0])
        except ConfigError as exc:
            raise ConfigError(f"event {self.kind!r} at {self.time:g} s: {exc}") from None
        lo, hi = float(config.f_min[i]), float(config.f_max[i])
        if self.kind == "stuck" and not lo <= self.thrust <= hi:
            raise ConfigError(
                f"event 'stuck' of {config.names[i]}: thrust {self.thrust:g} N is outside "
                f"its limits [{lo:g}, {hi:g}] N"
            )
        return i

"""The physics of a real plant: orbit, disturbances, thruster errors and sensors.

Each piece is a frozen dataclass in SI units, validated on construction (a
:class:`~thrustalloc.errors.ConfigError` naming the field and the fix), with documented
defaults, and one per-step interface:

- :class:`HillFrame` (:mod:`.hill`): a circular reference orbit; the plant's position
  becomes relative to it, in its Hill frame, moving by Clohessy-Wiltshire or the exact
  relative two-body equations; :func:`cw_state` is the closed-form CW solution.
- :class:`ConstantTorque`, :class:`ConstantForce`, :class:`GravityGradient`
  (:mod:`.disturbances`): ``wrench(t, state, inertia, orbit)``.
- :class:`Environment` (:mod:`.environment`): an orbit and disturbances, as the kernel
  vector the plant integrates, and ``acceleration``, ``wrench`` and ``feedforward``.
- :class:`ExecutionErrors` and :class:`ThrusterResponse` (:mod:`.thruster_errors`): the
  paper's execution errors per firing, first-order rise and fall, minimum impulse bit.
- :class:`SensorNoise` (:mod:`.sensors`): ``sensors().measure(state)``.

:class:`thrustalloc.sim.body.Plant` takes ``environment``, ``errors`` and ``response``,
and ``Plant.advance(..., t=...)`` integrates them. Importing this package imports
neither numba nor anything heavy: the kernel functions are loaded on first use.
"""

from __future__ import annotations

from thrustalloc.sim.plant.disturbances import ConstantForce, ConstantTorque, GravityGradient
from thrustalloc.sim.plant.environment import Environment
from thrustalloc.sim.plant.hill import MU_EARTH, HillFrame, cw_state
from thrustalloc.sim.plant.sensors import NoisySensors, SensorNoise
from thrustalloc.sim.plant.thruster_errors import (
    ErrorSampler,
    ExecutionErrors,
    ResponseState,
    ThrusterResponse,
)

__all__ = [
    "MU_EARTH",
    "ConstantForce",
    "ConstantTorque",
    "Environment",
    "ErrorSampler",
    "ExecutionErrors",
    "GravityGradient",
    "HillFrame",
    "NoisySensors",
    "ResponseState",
    "SensorNoise",
    "ThrusterResponse",
    "cw_state",
]

"""A thrustalloc layout as Basilisk thrusters and as Basilisk's thruster configuration.

:func:`thruster_effector` builds the simulated thrusters (``thrusterDynamicEffector``);
:func:`thruster_config_message` the flight-software ``THRArrayConfigMsg`` that Basilisk's
own firing modules read.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.basilisk._bsk import FloatArray, check_count, column, require_basilisk
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError

__all__ = ["thruster_config_message", "thruster_effector"]


def _per_thruster(value: float | ArrayLike, n: int, what: str) -> FloatArray:
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise OptionError(
            f"{what}: expected one finite value >= 0 or {n} of them, found {value!r}"
        )
    return arr


def thruster_effector(
    config: ThrusterConfig,
    *,
    min_on_time: float | ArrayLike = 0.0,
    model_tag: str = "thrustalloc_thrusters",
) -> Any:
    """Basilisk thrusters for a layout.

    Parameters
    ----------
    config : ThrusterConfig
        The layout. Each thruster becomes a ``THRSimConfig`` at ``config.positions``
        (``thrLoc_B``, the body frame B of the layout) pushing along
        ``config.directions`` (``thrDir_B``) with ``MaxThrust = config.f_max``.
    min_on_time : float or array_like, shape (n,)
        ``MinOnTime`` of each thruster, s: Basilisk ignores shorter commands.
    model_tag : str
        ``ModelTag`` of the effector.

    Returns
    -------
    Basilisk.simulation.thrusterDynamicEffector.ThrusterDynamicEffector
        Add it to the spacecraft (``sc.addDynamicEffector``) and to a task; subscribe its
        ``cmdsInMsg`` to the on-time commands. The spacecraft's centre of mass is set on
        the hub (``hub.r_BcB_B = config.com``), as :func:`run_scenario` does.

    Notes
    -----
    No ramps, no dispersions, no mass flow (``steadyIsp = 0``, ``updateOnly``): the
    thrusters are the ideal on/off valves the allocator and the harness assume.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> layout = ta.load_config("paper16")
    >>> from thrustalloc.basilisk import thruster_effector
    >>> effector = thruster_effector(layout, min_on_time=0.02)
    >>> effector.ModelTag, len(effector.thrusterData)
    ('thrustalloc_thrusters', 16)
    """
    require_basilisk()
    from Basilisk.simulation import thrusterDynamicEffector

    check_count(config)
    t_min = _per_thruster(min_on_time, config.n, "min_on_time")
    effector = thrusterDynamicEffector.ThrusterDynamicEffector()
    effector.ModelTag = model_tag
    for i in range(config.n):
        thr = thrusterDynamicEffector.THRSimConfig()
        thr.thrLoc_B = column(config.positions[i])
        thr.thrDir_B = column(config.directions[i])
        thr.MaxThrust = float(config.f_max[i])
        thr.MinOnTime = float(t_min[i])
        thr.steadyIsp = 0.0
        thr.updateOnly = True
        thr.label = config.names[i]
        effector.addThruster(thr)
    return effector


def thruster_config_message(config: ThrusterConfig) -> Any:
    """The flight-software ``THRArrayConfigMsg`` of a layout.

    Positions relative to the centre of mass, directions and maximum thrust, as
    Basilisk's ``fswSetupThrusters`` writes them.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> layout = ta.load_config("paper16")
    >>> from thrustalloc.basilisk import thruster_config_message
    >>> thruster_config_message(layout).read().numThrusters
    16
    """
    require_basilisk()
    check_count(config)
    return thruster_array_config(
        config.f_max, positions=config.positions - config.com, directions=config.directions
    )


def thruster_array_config(
    f_max: ArrayLike,
    *,
    positions: ArrayLike | None = None,
    directions: ArrayLike | None = None,
) -> Any:
    """A written ``THRArrayConfigMsg``: maximum thrusts and, if given, geometry.

    Parameters
    ----------
    f_max : array_like, shape (n,)
        ``maxThrust`` of each thruster, N.
    positions, directions : array_like, shape (n, 3), optional
        ``rThrust_B`` (relative to the centre of mass) and ``tHatThrust_B``; left at
        Basilisk's zeros when not given (the firing modules read only ``maxThrust``).

    Returns
    -------
    Basilisk.architecture.messaging.THRArrayConfigMsg
    """
    from Basilisk.architecture import messaging

    fmax = np.asarray(f_max, dtype=float)
    r = None if positions is None else np.asarray(positions, dtype=float)
    d = None if directions is None else np.asarray(directions, dtype=float)
    payload = messaging.THRArrayConfigMsgPayload()
    payload.numThrusters = fmax.size
    for i in range(fmax.size):
        thr = messaging.THRConfigMsgPayload()
        if r is not None:
            thr.rThrust_B = r[i].tolist()
        if d is not None:
            thr.tHatThrust_B = d[i].tolist()
        thr.maxThrust = float(fmax[i])
        messaging.ThrustConfigArray_setitem(payload.thrusters, i, thr)
    return messaging.THRArrayConfigMsg().write(payload)

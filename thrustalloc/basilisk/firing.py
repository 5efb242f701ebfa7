"""Basilisk's own firing modules on a sequence of thrust commands.

:func:`basilisk_on_times` runs ``thrFiringSchmitt`` or ``thrFiringRemainder`` in a small
Basilisk simulation, to check :class:`~thrustalloc.pulses.PulseModulator` against.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.basilisk._bsk import FloatArray, nanos, require_basilisk
from thrustalloc.basilisk.thrusters import thruster_array_config
from thrustalloc.errors import OptionError

__all__ = ["basilisk_on_times"]


def basilisk_on_times(
    f_max: ArrayLike,
    period: float,
    thrusts: ArrayLike,
    *,
    min_on_time: float,
    mode: str,
    level_on: float = 0.75,
    level_off: float = 0.25,
    off_pulsing: bool = False,
) -> FloatArray:
    """On-times Basilisk's own firing module gives for a sequence of thrust commands.

    Runs ``thrFiringSchmitt`` (``mode="schmitt"``) or ``thrFiringRemainder``
    (``mode="remainder"``) in a small Basilisk simulation at the rate ``period``,
    feeding one ``THRArrayCmdForceMsg`` per call and recording ``THRArrayOnTimeCmdMsg``.

    Parameters
    ----------
    f_max : array_like, shape (n,)
        Maximum thrust of each thruster, N.
    period : float
        Control period, s.
    thrusts : array_like, shape (k, n)
        One row of thrust commands per period, N.
    min_on_time, level_on, level_off : float
        ``thrMinFireTime``, ``level_on`` and ``level_off`` of the module.
    mode : {"schmitt", "remainder"}
    off_pulsing : bool
        ``baseThrustState = 1``: the rows are changes from full thrust, ``F - f_max``.

    Returns
    -------
    ndarray, shape (k, n)
        The module's ``OnTimeRequest`` for each row, s, exactly as Basilisk writes it
        (saturated thrusters at ``1.1 * period``). Basilisk's modules measure the period
        between calls and write zeros on the first two updates of a run started at
        ``t = 0``; those warm-up calls are run before the first row and dropped.

    Examples
    --------
    >>> from thrustalloc.basilisk import basilisk_on_times
    >>> basilisk_on_times([0.04, 0.04], 0.1, [[0.004, 0.03], [0.004, 0.03]],
    ...                   min_on_time=0.02, mode="remainder").round(9).tolist()
    [[0.0, 0.075], [0.02, 0.075]]
    """
    require_basilisk()
    from Basilisk.architecture import messaging, sysModel
    from Basilisk.fswAlgorithms import thrFiringRemainder, thrFiringSchmitt
    from Basilisk.utilities import SimulationBaseClass

    fmax = np.asarray(f_max, dtype=float)
    rows = np.asarray(thrusts, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != fmax.size:
        raise OptionError(f"thrusts: expected shape (k, {fmax.size}), found shape {rows.shape}")
    if mode not in ("schmitt", "remainder"):
        raise OptionError(f"mode: {mode!r}; Basilisk has 'schmitt' and 'remainder'")
    warmup = 2
    feed = np.vstack([np.zeros((warmup, fmax.size)), rows])

    class Feeder(sysModel.SysModel):  # type: ignore[misc, name-defined]
        def __init__(self) -> None:
            super().__init__()
            self.msg = messaging.THRArrayCmdForceMsg()
            self.payload = messaging.THRArrayCmdForceMsgPayload()
            self.k = 0

        def Reset(self, CurrentSimNanos: int) -> None:  # noqa: ARG002 (Basilisk calls it so)
            self.k = 0

        def UpdateState(self, CurrentSimNanos: int) -> None:
            self.payload.thrForce = feed[min(self.k, len(feed) - 1)].tolist()
            self.msg.write(self.payload, CurrentSimNanos, self.moduleID)
            self.k += 1

    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("firing")
    proc.addTask(sim.CreateNewTask("firing", nanos(period)))
    feeder = Feeder()
    if mode == "schmitt":
        module = thrFiringSchmitt.thrFiringSchmitt()
        module.level_on = float(level_on)
        module.level_off = float(level_off)
    else:
        module = thrFiringRemainder.thrFiringRemainder()
    module.thrMinFireTime = float(min_on_time)
    module.baseThrustState = 1 if off_pulsing else 0
    conf = thruster_array_config(fmax)
    module.thrConfInMsg.subscribeTo(conf)
    module.thrForceInMsg.subscribeTo(feeder.msg)
    recorder = module.onTimeOutMsg.recorder()
    sim.AddModelToTask("firing", feeder, None, 20)
    sim.AddModelToTask("firing", module, None, 10)
    sim.AddModelToTask("firing", recorder, None, 0)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(nanos(period) * (len(feed) - 1))
    sim.ExecuteSimulation()
    out = np.array(recorder.OnTimeRequest)[:, : fmax.size]
    return out[warmup:]

"""What the two allocation modules share: wrench in, rate check, record, commands out.

The wrench they read, the task rate they check, the record they keep and the thrust
and on-time commands they write.
:func:`~thrustalloc.basilisk.allocator_module` (thrusts, then a pulse modulator) and
:func:`~thrustalloc.basilisk.on_time_module` (an allocator that gives on-times) are both
built on :func:`command_module_class`. Nothing here imports Basilisk at module level.
"""

from __future__ import annotations

import functools
import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from thrustalloc.basilisk._bsk import NS, FloatArray
from thrustalloc.errors import OptionError

if TYPE_CHECKING:  # pragma: no cover
    from thrustalloc.allocators import Allocator

__all__ = ["BASILISK_SATURATION", "StepRecord", "command_module_class", "on_time_list"]

#: A saturated thruster is commanded this many periods, as Basilisk's firing modules do,
#: so that it stays open until the next command replaces the old one.
BASILISK_SATURATION = 1.1


def on_time_list(on_times: FloatArray, period: float) -> list[float]:
    """On-times for Basilisk's message: saturated ones are stretched past the period.

    Examples
    --------
    >>> import numpy as np
    >>> on_time_list(np.array([0.0, 0.05, 0.1]), 0.1)
    [0.0, 0.05, 0.11000000000000001]
    """
    out = np.where(on_times >= period, BASILISK_SATURATION * period, on_times)
    return out.tolist()


@dataclass
class StepRecord:
    """What the allocator module did in one control period."""

    time: float
    wrench: FloatArray
    thrusts: FloatArray
    on_times: FloatArray
    status: str
    allocate_time: float


@functools.cache
def command_module_class() -> type:
    """The base of the modules that turn a wrench command into thruster commands.

    Its subclasses name themselves in ``label``, whose period the task must match in
    ``period_owner`` and what to rebuild in ``period_fix`` (for the error when the task
    rate is another), and call, in ``UpdateState``, :meth:`check_rate`,
    :meth:`read_wrench`, :meth:`timed_allocate`, :meth:`keep` and :meth:`write_commands`.
    """
    from Basilisk.architecture import messaging, sysModel

    class CommandModule(sysModel.SysModel):  # type: ignore[misc, name-defined]
        """Wrench command in (``cmdTorqueInMsg``, ``cmdForceInMsg``), commands out."""

        label = "allocation module"
        period_owner = "allocator's"
        period_fix = "allocator"

        def __init__(self, allocator: Allocator, record: bool) -> None:
            super().__init__()
            self.allocator = allocator
            self.record = record
            self.cmdTorqueInMsg = messaging.CmdTorqueBodyMsgReader()
            self.cmdForceInMsg = messaging.CmdForceBodyMsgReader()
            self.onTimeOutMsg = messaging.THRArrayOnTimeCmdMsg()
            self.thrForceOutMsg = messaging.THRArrayCmdForceMsg()
            self._on_payload = messaging.THRArrayOnTimeCmdMsgPayload()
            self._force_payload = messaging.THRArrayCmdForceMsgPayload()
            self._zero_payload = messaging.THRArrayOnTimeCmdMsgPayload
            self.records: list[StepRecord] = []
            self.statuses: Counter[str] = Counter()
            self.last: Any = None
            self._prev_nanos: int | None = None
            self._wrench = np.zeros(6)

        def Reset(self, CurrentSimNanos: int) -> None:
            self._prev_nanos = None
            self.onTimeOutMsg.write(self._zero_payload(), CurrentSimNanos, self.moduleID)

        def check_rate(self, nanos: int, period: float) -> None:
            """Refuse a task rate other than ``period`` (from the second call on)."""
            if self._prev_nanos is not None:
                step = (nanos - self._prev_nanos) / NS
                if not math.isclose(step, period, rel_tol=1e-9):
                    raise OptionError(
                        f"{self.label}: called every {step:g} s but its {self.period_owner} "
                        f"period is {period:g} s; build the {self.period_fix} with the "
                        "task's rate"
                    )
            self._prev_nanos = nanos

        def read_wrench(self) -> FloatArray:
            """The commanded wrench ``[torque, force]`` (zero for an unlinked input)."""
            w = self._wrench
            w[:3] = (
                self.cmdTorqueInMsg().torqueRequestBody if self.cmdTorqueInMsg.isLinked() else 0.0
            )
            w[3:] = self.cmdForceInMsg().forceRequestBody if self.cmdForceInMsg.isLinked() else 0.0
            return w

        def timed_allocate(self, w: FloatArray) -> tuple[Any, float]:
            """The allocator's answer to ``w`` and the seconds ``allocate()`` took."""
            t0 = time.perf_counter()
            answer = self.allocator.allocate(w)
            return answer, time.perf_counter() - t0

        def keep(
            self, nanos: int, w: FloatArray, answer: Any, on: FloatArray, elapsed: float
        ) -> None:
            """Count the answer's status and, when recording, keep its ``StepRecord``."""
            self.last = answer
            self.statuses[str(answer.status)] += 1
            if self.record:
                self.records.append(
                    StepRecord(
                        nanos / NS,
                        w.copy(),
                        np.array(answer.thrusts),
                        on,
                        str(answer.status),
                        elapsed,
                    )
                )

        def write_commands(
            self, thrusts: FloatArray, on: FloatArray, period: float, nanos: int
        ) -> None:
            """Write the thrusts (NaN as 0) and the on-times (saturated ones stretched)."""
            self._force_payload.thrForce = np.nan_to_num(thrusts).tolist()
            self.thrForceOutMsg.write(self._force_payload, nanos, self.moduleID)
            self._on_payload.OnTimeRequest = on_time_list(on, period)
            self.onTimeOutMsg.write(self._on_payload, nanos, self.moduleID)

    return CommandModule

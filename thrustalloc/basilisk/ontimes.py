"""A Basilisk module for allocators that answer with on-times (the ``onoff`` allocator).

:func:`on_time_module` reads the wrench command (``CmdTorqueBodyMsg`` and
``CmdForceBodyMsg``), allocates it, and writes the answer's own on-times to
``THRArrayOnTimeCmdMsg``: no pulse modulator, the allocator has chosen them with the
minimum on-time in its optimisation. For allocators of continuous thrust, use
:func:`~thrustalloc.basilisk.allocator_module` with a
:class:`~thrustalloc.pulses.PulseModulator`.

The module class subclasses Basilisk's ``SysModel``: it is made on the first call,
when Basilisk is imported.
"""

from __future__ import annotations

import functools
import math
import time
from collections import Counter
from typing import TYPE_CHECKING, Any

import numpy as np

from thrustalloc.basilisk._bsk import NS, check_count, require_basilisk
from thrustalloc.basilisk.modules import BASILISK_SATURATION, StepRecord
from thrustalloc.errors import OptionError

if TYPE_CHECKING:  # pragma: no cover
    from thrustalloc.allocators import Allocator

__all__ = ["on_time_module"]


def on_time_module(
    allocator: Allocator, *, record: bool = False, model_tag: str = "thrustalloc_on_times"
) -> Any:
    """A Basilisk module that allocates a wrench command and writes the answer's on-times.

    Parameters
    ----------
    allocator : Allocator
        An allocator whose answers carry ``on_times`` and which plans for a ``period``
        (``thrustalloc.allocator("onoff", config, period=...)``); ``period`` must be the
        rate of the task the module runs in (checked every call).
    record : bool
        Keep a ``StepRecord`` of every call in
        ``module.records``.
    model_tag : str
        ``ModelTag`` of the module.

    Returns
    -------
    Basilisk.architecture.sysModel.SysModel
        With readers ``cmdTorqueInMsg`` (``CmdTorqueBodyMsg``) and ``cmdForceInMsg``
        (``CmdForceBodyMsg``), either may stay unlinked (zero); outputs ``onTimeOutMsg``
        (``THRArrayOnTimeCmdMsg``, for ``thrusterDynamicEffector.cmdsInMsg``) and
        ``thrForceOutMsg`` (``THRArrayCmdForceMsg``, the period-average thrusts);
        attributes ``last`` (the last answer), ``statuses`` (a Counter) and ``records``.

    Raises
    ------
    OptionError
        An allocator without a ``period`` (one of continuous thrust).
    ConfigError
        A layout with more thrusters than Basilisk's messages carry.

    Notes
    -----
    An on-time of the whole period is written as ``1.1 * period``, as Basilisk's firing
    modules and :func:`~thrustalloc.basilisk.allocator_module` do, so that the valve
    stays open until the next command. A ``failed`` answer fires what it says (the
    ``f_min`` command).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.basilisk import on_time_module
    >>> alloc = ta.allocator("onoff", ta.load_config("paper16"), period=0.1)
    >>> module = on_time_module(alloc, record=True)
    >>> module.period, type(module.onTimeOutMsg).__name__
    (0.1, 'THRArrayOnTimeCmdMsg')
    """
    period = getattr(allocator, "period", None)
    if not isinstance(period, float):
        raise OptionError(
            f"on_time_module: allocator {allocator.name!r} gives thrusts, not on-times; use "
            "allocator_module with a PulseModulator, or the onoff allocator"
        )
    require_basilisk()
    from Basilisk.architecture import messaging

    check_count(allocator.config)
    module = _module_class()(allocator, period, record, messaging)
    module.ModelTag = model_tag
    return module


@functools.cache
def _module_class() -> type:
    from Basilisk.architecture import sysModel

    class OnTimeModule(sysModel.SysModel):  # type: ignore[misc, name-defined]
        """Wrench command -> allocation with on-times -> on-time command."""

        def __init__(self, allocator: Allocator, period: float, record: bool, messaging: Any):
            super().__init__()
            self.allocator, self.period, self.record = allocator, period, record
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

        def UpdateState(self, CurrentSimNanos: int) -> None:
            if self._prev_nanos is not None:
                step = (CurrentSimNanos - self._prev_nanos) / NS
                if not math.isclose(step, self.period, rel_tol=1e-9):
                    raise OptionError(
                        f"on-time module: called every {step:g} s but its allocator's period "
                        f"is {self.period:g} s; build the allocator with the task's rate"
                    )
            self._prev_nanos = CurrentSimNanos
            w = self._wrench
            w[:3] = (
                self.cmdTorqueInMsg().torqueRequestBody if self.cmdTorqueInMsg.isLinked() else 0.0
            )
            w[3:] = self.cmdForceInMsg().forceRequestBody if self.cmdForceInMsg.isLinked() else 0.0
            t0 = time.perf_counter()
            answer = self.allocator.allocate(w)
            elapsed = time.perf_counter() - t0
            on = np.array(answer.on_times, dtype=float)
            self.last = answer
            self.statuses[str(answer.status)] += 1
            if self.record:
                self.records.append(
                    StepRecord(
                        CurrentSimNanos / NS,
                        w.copy(),
                        np.array(answer.thrusts),
                        on,
                        str(answer.status),
                        elapsed,
                    )
                )
            self._force_payload.thrForce = np.nan_to_num(answer.thrusts).tolist()
            self.thrForceOutMsg.write(self._force_payload, CurrentSimNanos, self.moduleID)
            full = on >= self.period
            self._on_payload.OnTimeRequest = np.where(
                full, BASILISK_SATURATION * self.period, on
            ).tolist()
            self.onTimeOutMsg.write(self._on_payload, CurrentSimNanos, self.moduleID)

    return OnTimeModule

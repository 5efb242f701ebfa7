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
from typing import TYPE_CHECKING, Any

import numpy as np

from thrustalloc.basilisk._bsk import check_count, require_basilisk
from thrustalloc.basilisk.commands import command_module_class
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

    check_count(allocator.config)
    module = _module_class()(allocator, period, record)
    module.ModelTag = model_tag
    return module


@functools.cache
def _module_class() -> type:
    class OnTimeModule(command_module_class()):  # type: ignore[misc]
        """Wrench command -> allocation with on-times -> on-time command."""

        label = "on-time module"

        def __init__(self, allocator: Allocator, period: float, record: bool) -> None:
            super().__init__(allocator, record)
            self.period = period

        def UpdateState(self, CurrentSimNanos: int) -> None:
            self.check_rate(CurrentSimNanos, self.period)
            w = self.read_wrench()
            answer, elapsed = self.timed_allocate(w)
            on = np.array(answer.on_times, dtype=float)
            self.keep(CurrentSimNanos, w, answer, on, elapsed)
            self.write_commands(answer.thrusts, on, self.period, CurrentSimNanos)

    return OnTimeModule

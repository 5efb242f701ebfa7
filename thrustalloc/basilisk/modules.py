"""Basilisk modules (``SysModel``) that put thrustalloc inside a Basilisk control loop.

- :func:`allocator_module` reads a wrench command (``CmdTorqueBodyMsg`` and
  ``CmdForceBodyMsg``), allocates it with any thrustalloc allocator, turns the thrusts
  into on-times with a :class:`~thrustalloc.pulses.PulseModulator` and writes
  ``THRArrayOnTimeCmdMsg``.
- :func:`controller_module` wraps a controller callable ``(state, t) -> wrench`` (such
  as :class:`thrustalloc.sim.PDController`) as a module that reads the spacecraft state
  and writes the two wrench messages.
- :func:`guidance_module` is the same PD law fed by Basilisk's guidance chain: it reads
  ``AttGuidMsg`` (e.g. from ``attTrackingError``) and the navigation messages.

The module classes subclass Basilisk's ``SysModel``, so they are made on the first call,
when Basilisk is imported.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from thrustalloc.basilisk._bsk import NS, FloatArray, check_count, require_basilisk
from thrustalloc.basilisk.commands import BASILISK_SATURATION, StepRecord, command_module_class
from thrustalloc.errors import OptionError
from thrustalloc.numeric import real_vector3
from thrustalloc.pulses import PulseModulator

if TYPE_CHECKING:  # pragma: no cover
    from thrustalloc.allocators import Allocator

__all__ = [
    "BASILISK_SATURATION",
    "StepRecord",
    "allocator_module",
    "controller_module",
    "guidance_module",
]


# ------------------------------------------------------------------------ allocator
def allocator_module(
    allocator: Allocator,
    modulator: PulseModulator,
    *,
    record: bool = False,
    model_tag: str = "thrustalloc_allocator",
) -> Any:
    """A Basilisk module that allocates a wrench command and writes on-times.

    Parameters
    ----------
    allocator : Allocator
        Any thrustalloc allocator (``thrustalloc.allocator(name, config)``), built once.
    modulator : PulseModulator
        Turns the thrusts into on-times; its ``period`` must be the rate of the task the
        module runs in (checked every call). For no minimum on-time, use
        ``PulseModulator(config.f_max, period, mode="plain")``.
    record : bool
        Keep a ``StepRecord`` of every call in ``module.records``.
    model_tag : str
        ``ModelTag`` of the module.

    Returns
    -------
    Basilisk.architecture.sysModel.SysModel
        With readers ``cmdTorqueInMsg`` (``CmdTorqueBodyMsg``, torque about the centre of
        mass in the body frame) and ``cmdForceInMsg`` (``CmdForceBodyMsg``, body frame),
        either may stay unlinked (zero); outputs ``onTimeOutMsg``
        (``THRArrayOnTimeCmdMsg``, for ``thrusterDynamicEffector.cmdsInMsg``) and
        ``thrForceOutMsg`` (``THRArrayCmdForceMsg``, the allocated thrusts); attributes
        ``last`` (the last ``Allocation``), ``statuses`` (a Counter) and ``records``.

    Notes
    -----
    A saturated thruster (on-time = period) is written as ``1.1 * period``, as
    Basilisk's firing modules do, so that it stays open until the next command. An
    allocation without finite thrusts (status ``failed``) fires nothing that period.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> layout = ta.load_config("paper16")
    >>> from thrustalloc.basilisk import allocator_module
    >>> module = allocator_module(ta.allocator("lp", layout), ta.PulseModulator(layout.f_max, 0.1))
    >>> module.ModelTag
    'thrustalloc_allocator'
    """
    require_basilisk()
    config = allocator.config
    if modulator.off_pulsing:
        raise OptionError(
            "modulator: off-pulsing takes F - f_max, an allocator gives thrusts; build the "
            "PulseModulator with off_pulsing=False"
        )
    if modulator.n != config.n:
        raise OptionError(
            f"modulator: built for {modulator.n} thrusters, the allocator's layout has {config.n}"
        )
    check_count(config)
    cls = _allocator_module_class()
    module = cls(allocator, modulator, record)
    module.ModelTag = model_tag
    return module


def _allocator_module_class() -> type:
    class AllocatorModule(command_module_class()):  # type: ignore[misc]
        """Wrench command -> allocation -> pulse modulation -> on-time command."""

        label = "allocator module"
        period_owner = "modulator's"
        period_fix = "PulseModulator"

        def __init__(self, allocator: Allocator, modulator: PulseModulator, record: bool) -> None:
            super().__init__(allocator, record)
            self.modulator = modulator
            self._n = allocator.config.n

        def Reset(self, CurrentSimNanos: int) -> None:
            self.modulator.reset()
            super().Reset(CurrentSimNanos)

        def UpdateState(self, CurrentSimNanos: int) -> None:
            self.check_rate(CurrentSimNanos, self.modulator.period)
            w = self.read_wrench()
            alloc, elapsed = self.timed_allocate(w)
            thrusts = alloc.thrusts
            if np.all(np.isfinite(thrusts)):
                on = self.modulator.on_times(thrusts)
            else:
                on = np.zeros(self._n)
            self.keep(CurrentSimNanos, w, alloc, on, elapsed)
            self.write_commands(thrusts, on, self.modulator.period, CurrentSimNanos)

    return AllocatorModule


# ------------------------------------------------------------------------ wrench sources
@functools.cache
def _wrench_module_class() -> type:
    """The base of the modules that write a wrench command for :func:`allocator_module`."""
    from Basilisk.architecture import messaging, sysModel

    class WrenchModule(sysModel.SysModel):  # type: ignore[misc, name-defined]
        """Outputs ``cmdTorqueOutMsg`` and ``cmdForceOutMsg``; checks its inputs on reset.

        A subclass names its readers in ``inputs`` and itself in ``label`` (for the
        error when one is not linked), and calls :meth:`write_wrench` in ``UpdateState``.
        """

        label = "wrench module"
        inputs: tuple[str, ...] = ()

        def __init__(self) -> None:
            super().__init__()
            self.cmdTorqueOutMsg = messaging.CmdTorqueBodyMsg()
            self.cmdForceOutMsg = messaging.CmdForceBodyMsg()
            self._torque = messaging.CmdTorqueBodyMsgPayload()
            self._force = messaging.CmdForceBodyMsgPayload()

        def Reset(self, CurrentSimNanos: int) -> None:  # noqa: ARG002 (Basilisk calls it so)
            for name in self.inputs:
                if not getattr(self, name).isLinked():
                    raise OptionError(f"{self.label}: {name} is not linked")

        def write_wrench(self, torque: FloatArray, force: FloatArray, nanos: int) -> None:
            """Write body-frame torque (N·m) and force (N) stamped at ``nanos``."""
            self._torque.torqueRequestBody = torque.tolist()
            self._force.forceRequestBody = force.tolist()
            self.cmdTorqueOutMsg.write(self._torque, nanos, self.moduleID)
            self.cmdForceOutMsg.write(self._force, nanos, self.moduleID)

    return WrenchModule


def controller_module(
    controller: Callable[[Any, float], ArrayLike],
    *,
    model_tag: str = "thrustalloc_controller",
) -> Any:
    """A Basilisk module that asks a controller for a wrench each time it runs.

    Parameters
    ----------
    controller : callable
        ``controller(state, t) -> [Tx, Ty, Tz, Fx, Fy, Fz]`` (body frame, N·m about the
        centre of mass, N), with ``state`` a :class:`thrustalloc.sim.State` (centre-of-mass
        position and velocity in the inertial frame, the body-to-inertial quaternion
        ``[w, x, y, z]``, the body rate) and ``t`` the simulation time, s.
    model_tag : str
        ``ModelTag`` of the module.

    Returns
    -------
    Basilisk.architecture.sysModel.SysModel
        With the reader ``scStateInMsg`` (``SCStatesMsg``, from ``spacecraft``) and the
        outputs ``cmdTorqueOutMsg`` (``CmdTorqueBodyMsg``) and ``cmdForceOutMsg``
        (``CmdForceBodyMsg``), for :func:`allocator_module`.

    Examples
    --------
    >>> from thrustalloc.basilisk import controller_module
    >>> module = controller_module(lambda state, t: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    >>> module.ModelTag
    'thrustalloc_controller'
    """
    require_basilisk()
    from Basilisk.architecture import messaging
    from Basilisk.utilities import RigidBodyKinematics

    from thrustalloc.sim.body import State

    class ControllerModule(_wrench_module_class()):  # type: ignore[misc]
        """Spacecraft state -> controller -> wrench command."""

        label = "controller module"
        inputs = ("scStateInMsg",)

        def __init__(self) -> None:
            super().__init__()
            self.scStateInMsg = messaging.SCStatesMsgReader()

        def UpdateState(self, CurrentSimNanos: int) -> None:
            sc = self.scStateInMsg()
            state = State(
                np.array(sc.r_CN_N, dtype=float),
                np.array(sc.v_CN_N, dtype=float),
                np.asarray(RigidBodyKinematics.MRP2EP(sc.sigma_BN), dtype=float),
                np.array(sc.omega_BN_B, dtype=float),
            )
            wrench = np.asarray(controller(state, CurrentSimNanos / NS), dtype=float)
            self.write_wrench(wrench[:3], wrench[3:], CurrentSimNanos)

    module = ControllerModule()
    module.ModelTag = model_tag
    return module


def guidance_module(
    body: Any,
    target_position: ArrayLike,
    gains: Any = None,
    *,
    model_tag: str = "thrustalloc_guidance",
) -> Any:
    r"""A Basilisk module: PD control from attitude guidance and translational navigation.

    The control law of :class:`thrustalloc.sim.PDController`, fed by Basilisk's own
    guidance chain instead of the true state:

    .. math::

        \tau_B = -J \left(\omega_a^2 \, 2\,\mathrm{sgn}(q_w)\, q_v
                 + 2 \zeta_a \omega_a \, \omega_{BR}\right), \qquad
        f_B = [BN] \left(-m \left(\omega_p^2 (r - r_t) + 2 \zeta_p \omega_p v\right)\right)

    with ``q`` the quaternion of ``sigma_BR`` (the attitude error, e.g. from
    ``attTrackingError``), ``omega_BR_B`` the rate error, ``r, v`` from the translational
    navigation message and ``[BN]`` from the attitude navigation message. For an
    inertially fixed reference (``inertial3D``) and perfect navigation it asks for the
    same wrench as ``PDController`` (tested).

    Parameters
    ----------
    body : thrustalloc.sim.RigidBody
        Mass and inertia the controller assumes.
    target_position : array_like, shape (3,)
        Inertial position to reach, m.
    gains : thrustalloc.sim.Gains, optional
        Bandwidths and damping ratios; default ``Gains()``.
    model_tag : str
        ``ModelTag`` of the module.

    Returns
    -------
    Basilisk.architecture.sysModel.SysModel
        With readers ``attGuidInMsg`` (``AttGuidMsg``), ``transNavInMsg``
        (``NavTransMsg``) and ``attNavInMsg`` (``NavAttMsg``), and outputs
        ``cmdTorqueOutMsg`` and ``cmdForceOutMsg`` for :func:`allocator_module`.

    Examples
    --------
    >>> from thrustalloc.basilisk import guidance_module
    >>> from thrustalloc.sim import RigidBody
    >>> guidance_module(RigidBody(mass=50.0), target_position=[0.0, 0.0, 0.0]).ModelTag
    'thrustalloc_guidance'
    """
    require_basilisk()
    from Basilisk.architecture import messaging
    from Basilisk.utilities import RigidBodyKinematics

    from thrustalloc.sim.controller import Gains

    g = gains if gains is not None else Gains()
    target = real_vector3(target_position, "target_position", OptionError)
    inertia = np.array(body.inertia, dtype=float)
    kpa = g.attitude_bandwidth**2
    kda = 2 * g.attitude_damping * g.attitude_bandwidth
    kpp = body.mass * g.position_bandwidth**2
    kdp = body.mass * 2 * g.position_damping * g.position_bandwidth

    class GuidanceModule(_wrench_module_class()):  # type: ignore[misc]
        """Attitude guidance and navigation -> PD wrench command."""

        label = "guidance module"
        inputs = ("attGuidInMsg", "transNavInMsg", "attNavInMsg")

        def __init__(self) -> None:
            super().__init__()
            self.attGuidInMsg = messaging.AttGuidMsgReader()
            self.transNavInMsg = messaging.NavTransMsgReader()
            self.attNavInMsg = messaging.NavAttMsgReader()

        def UpdateState(self, CurrentSimNanos: int) -> None:
            guid = self.attGuidInMsg()
            nav = self.transNavInMsg()
            att = self.attNavInMsg()
            q = np.asarray(RigidBodyKinematics.MRP2EP(guid.sigma_BR), dtype=float)
            sign = 1.0 if q[0] >= 0 else -1.0
            rate = np.array(guid.omega_BR_B, dtype=float)
            torque = -inertia @ (kpa * 2 * sign * q[1:] + kda * rate)
            f_n = -kpp * (np.array(nav.r_BN_N, dtype=float) - target) - kdp * np.array(
                nav.v_BN_N, dtype=float
            )
            f_b = np.asarray(RigidBodyKinematics.MRP2C(att.sigma_BN), dtype=float) @ f_n
            self.write_wrench(torque, f_b, CurrentSimNanos)

    module = GuidanceModule()
    module.ModelTag = model_tag
    return module

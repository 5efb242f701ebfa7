"""Basilisk adapter: thrustalloc layouts and allocators inside a Basilisk simulation.

Needs the ``basilisk`` extra (``pip install "thrustalloc[basilisk]"``, which installs
``bsk`` from PyPI). Basilisk is imported when a function of this module is first called,
never by ``import thrustalloc``.

- :func:`thruster_effector` turns a :class:`~thrustalloc.config.ThrusterConfig` into
  Basilisk's ``thrusterDynamicEffector`` (positions, directions, maximum thrust,
  minimum on-time), and :func:`thruster_config_message` into the flight-software
  ``THRArrayConfigMsg`` Basilisk's own firing modules read.
- :func:`allocator_module` builds a Basilisk Python module that, every control period,
  reads a wrench command (``CmdTorqueBodyMsg`` and ``CmdForceBodyMsg``), allocates it
  with any thrustalloc allocator, turns the thrusts into on-times with a
  :class:`~thrustalloc.pulses.PulseModulator` and writes ``THRArrayOnTimeCmdMsg``.
- :func:`controller_module` wraps a controller callable ``(state, t) -> wrench`` (such
  as :class:`thrustalloc.sim.PDController`) as a module that reads the spacecraft state
  and writes the two wrench messages: attitude and translation guidance in one piece.
- :func:`guidance_module` is the same PD law fed by Basilisk's guidance chain: it reads
  ``AttGuidMsg`` (e.g. from ``attTrackingError``) and the navigation messages.
- :func:`basilisk_on_times` runs Basilisk's own ``thrFiringSchmitt`` or
  ``thrFiringRemainder`` on a sequence of thrust commands, to check a modulator against.
- :func:`run_scenario` flies a :class:`thrustalloc.sim.Scenario` in Basilisk (spacecraft
  hub, thrusters, the modules above) and returns what the harness reports.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.pulses import PulseModulator

if TYPE_CHECKING:  # pragma: no cover
    from thrustalloc.allocators import Allocator

__all__ = [
    "BASILISK_SATURATION",
    "BasiliskRun",
    "allocator_module",
    "basilisk_on_times",
    "controller_module",
    "guidance_module",
    "require_basilisk",
    "run_scenario",
    "thruster_config_message",
    "thruster_effector",
]

FloatArray = NDArray[np.float64]

#: A saturated thruster is commanded this many periods, as Basilisk's firing modules do,
#: so that it stays open until the next command replaces the old one.
BASILISK_SATURATION = 1.1

_NS = 1_000_000_000


def require_basilisk() -> Any:
    """Import and return the ``Basilisk`` package.

    Raises
    ------
    ImportError
        One line saying how to install it, when ``bsk`` is not installed.
    """
    try:
        import Basilisk
    except ImportError:
        raise ImportError(
            "Basilisk is not installed: pip install 'thrustalloc[basilisk]' (installs bsk)"
        ) from None
    return Basilisk


def _nanos(seconds: float) -> int:
    return round(seconds * _NS)


def _check_count(config: ThrusterConfig) -> None:
    from Basilisk.architecture import messaging

    if config.n > messaging.MAX_EFF_CNT:
        raise ConfigError(
            f"layout: Basilisk messages carry at most {messaging.MAX_EFF_CNT} thrusters, "
            f"this layout has {config.n}"
        )


def _per_thruster(value: float | ArrayLike, n: int, what: str) -> FloatArray:
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise OptionError(
            f"{what}: expected one finite value >= 0 or {n} of them, found {value!r}"
        )
    return arr


# ------------------------------------------------------------------------ thrusters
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
    """
    require_basilisk()
    from Basilisk.simulation import thrusterDynamicEffector

    _check_count(config)
    t_min = _per_thruster(min_on_time, config.n, "min_on_time")
    effector = thrusterDynamicEffector.ThrusterDynamicEffector()
    effector.ModelTag = model_tag
    for i in range(config.n):
        thr = thrusterDynamicEffector.THRSimConfig()
        thr.thrLoc_B = [[float(v)] for v in config.positions[i]]
        thr.thrDir_B = [[float(v)] for v in config.directions[i]]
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
    """
    require_basilisk()
    from Basilisk.architecture import messaging

    _check_count(config)
    payload = messaging.THRArrayConfigMsgPayload()
    payload.numThrusters = config.n
    for i in range(config.n):
        thr = messaging.THRConfigMsgPayload()
        thr.rThrust_B = [float(v) for v in config.positions[i] - config.com]
        thr.tHatThrust_B = [float(v) for v in config.directions[i]]
        thr.maxThrust = float(config.f_max[i])
        messaging.ThrustConfigArray_setitem(payload.thrusters, i, thr)
    return messaging.THRArrayConfigMsg().write(payload)


def _basilisk_on_time_list(on_times: FloatArray, period: float) -> list[float]:
    """On-times for Basilisk's message: saturated ones are stretched past the period."""
    out = np.where(on_times >= period, BASILISK_SATURATION * period, on_times)
    return out.tolist()


# ------------------------------------------------------------------------ modules
@dataclass
class StepRecord:
    """What the allocator module did in one control period."""

    time: float
    wrench: FloatArray
    thrusts: FloatArray
    on_times: FloatArray
    status: str
    allocate_time: float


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
        Keep a :class:`StepRecord` of every call in ``module.records``.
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
    """
    require_basilisk()
    from Basilisk.architecture import messaging

    config = allocator.config
    if modulator.n != config.n:
        raise OptionError(
            f"modulator: built for {modulator.n} thrusters, the allocator's layout has {config.n}"
        )
    _check_count(config)
    cls = _allocator_module_class()
    module = cls(allocator, modulator, record, messaging)
    module.ModelTag = model_tag
    return module


def _allocator_module_class() -> type:
    from Basilisk.architecture import sysModel

    class AllocatorModule(sysModel.SysModel):  # type: ignore[misc, name-defined]
        """Wrench command -> allocation -> pulse modulation -> on-time command."""

        def __init__(
            self, allocator: Allocator, modulator: PulseModulator, record: bool, messaging: Any
        ) -> None:
            super().__init__()
            self.allocator = allocator
            self.modulator = modulator
            self.cmdTorqueInMsg = messaging.CmdTorqueBodyMsgReader()
            self.cmdForceInMsg = messaging.CmdForceBodyMsgReader()
            self.onTimeOutMsg = messaging.THRArrayOnTimeCmdMsg()
            self.thrForceOutMsg = messaging.THRArrayCmdForceMsg()
            self._on_payload = messaging.THRArrayOnTimeCmdMsgPayload()
            self._force_payload = messaging.THRArrayCmdForceMsgPayload()
            self._zero_payload = messaging.THRArrayOnTimeCmdMsgPayload
            self.record = record
            self.records: list[StepRecord] = []
            self.statuses: Counter[str] = Counter()
            self.last: Any = None
            self._prev_nanos: int | None = None
            self._n = allocator.config.n
            self._wrench = np.zeros(6)

        def Reset(self, CurrentSimNanos: int) -> None:
            self.modulator.reset()
            self._prev_nanos = None
            self.onTimeOutMsg.write(self._zero_payload(), CurrentSimNanos, self.moduleID)

        def UpdateState(self, CurrentSimNanos: int) -> None:
            if self._prev_nanos is not None:
                step = (CurrentSimNanos - self._prev_nanos) / _NS
                if not math.isclose(step, self.modulator.period, rel_tol=1e-9):
                    raise OptionError(
                        f"allocator module: called every {step:g} s but its modulator's "
                        f"period is {self.modulator.period:g} s; build the PulseModulator "
                        f"with the task's rate"
                    )
            self._prev_nanos = CurrentSimNanos
            w = self._wrench
            w[:3] = (
                self.cmdTorqueInMsg().torqueRequestBody if self.cmdTorqueInMsg.isLinked() else 0.0
            )
            w[3:] = self.cmdForceInMsg().forceRequestBody if self.cmdForceInMsg.isLinked() else 0.0
            t0 = time.perf_counter()
            alloc = self.allocator.allocate(w)
            elapsed = time.perf_counter() - t0
            thrusts = alloc.thrusts
            if np.all(np.isfinite(thrusts)):
                on = self.modulator.on_times(thrusts)
            else:
                on = np.zeros(self._n)
            self.last = alloc
            self.statuses[str(alloc.status)] += 1
            if self.record:
                self.records.append(
                    StepRecord(
                        CurrentSimNanos / _NS,
                        w.copy(),
                        np.array(thrusts),
                        on,
                        str(alloc.status),
                        elapsed,
                    )
                )
            self._force_payload.thrForce = np.nan_to_num(thrusts).tolist()
            self.thrForceOutMsg.write(self._force_payload, CurrentSimNanos, self.moduleID)
            self._on_payload.OnTimeRequest = _basilisk_on_time_list(on, self.modulator.period)
            self.onTimeOutMsg.write(self._on_payload, CurrentSimNanos, self.moduleID)

    return AllocatorModule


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
    """
    require_basilisk()
    from Basilisk.architecture import messaging, sysModel
    from Basilisk.utilities import RigidBodyKinematics

    from thrustalloc.sim.body import State

    class ControllerModule(sysModel.SysModel):  # type: ignore[misc, name-defined]
        """Spacecraft state -> controller -> wrench command."""

        def __init__(self) -> None:
            super().__init__()
            self.scStateInMsg = messaging.SCStatesMsgReader()
            self.cmdTorqueOutMsg = messaging.CmdTorqueBodyMsg()
            self.cmdForceOutMsg = messaging.CmdForceBodyMsg()
            self._torque = messaging.CmdTorqueBodyMsgPayload()
            self._force = messaging.CmdForceBodyMsgPayload()

        def Reset(self, CurrentSimNanos: int) -> None:
            if not self.scStateInMsg.isLinked():
                raise OptionError("controller module: scStateInMsg is not linked")

        def UpdateState(self, CurrentSimNanos: int) -> None:
            sc = self.scStateInMsg()
            state = State(
                np.array(sc.r_CN_N, dtype=float),
                np.array(sc.v_CN_N, dtype=float),
                np.asarray(RigidBodyKinematics.MRP2EP(sc.sigma_BN), dtype=float),
                np.array(sc.omega_BN_B, dtype=float),
            )
            wrench = np.asarray(controller(state, CurrentSimNanos / _NS), dtype=float)
            self._torque.torqueRequestBody = wrench[:3].tolist()
            self._force.forceRequestBody = wrench[3:].tolist()
            self.cmdTorqueOutMsg.write(self._torque, CurrentSimNanos, self.moduleID)
            self.cmdForceOutMsg.write(self._force, CurrentSimNanos, self.moduleID)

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
    """
    require_basilisk()
    from Basilisk.architecture import messaging, sysModel
    from Basilisk.utilities import RigidBodyKinematics

    from thrustalloc.sim.controller import Gains

    g = gains if gains is not None else Gains()
    target = np.array(target_position, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise OptionError(f"target_position: expected 3 finite numbers, found {target_position!r}")
    inertia = np.array(body.inertia, dtype=float)
    kpa = g.attitude_bandwidth**2
    kda = 2 * g.attitude_damping * g.attitude_bandwidth
    kpp = body.mass * g.position_bandwidth**2
    kdp = body.mass * 2 * g.position_damping * g.position_bandwidth

    class GuidanceModule(sysModel.SysModel):  # type: ignore[misc, name-defined]
        """Attitude guidance and navigation -> PD wrench command."""

        def __init__(self) -> None:
            super().__init__()
            self.attGuidInMsg = messaging.AttGuidMsgReader()
            self.transNavInMsg = messaging.NavTransMsgReader()
            self.attNavInMsg = messaging.NavAttMsgReader()
            self.cmdTorqueOutMsg = messaging.CmdTorqueBodyMsg()
            self.cmdForceOutMsg = messaging.CmdForceBodyMsg()
            self._torque = messaging.CmdTorqueBodyMsgPayload()
            self._force = messaging.CmdForceBodyMsgPayload()

        def Reset(self, CurrentSimNanos: int) -> None:
            for name in ("attGuidInMsg", "transNavInMsg", "attNavInMsg"):
                if not getattr(self, name).isLinked():
                    raise OptionError(f"guidance module: {name} is not linked")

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
            self._torque.torqueRequestBody = torque.tolist()
            self._force.forceRequestBody = f_b.tolist()
            self.cmdTorqueOutMsg.write(self._torque, CurrentSimNanos, self.moduleID)
            self.cmdForceOutMsg.write(self._force, CurrentSimNanos, self.moduleID)

    module = GuidanceModule()
    module.ModelTag = model_tag
    return module


# ------------------------------------------------------------------------ firing modules
def basilisk_on_times(
    f_max: ArrayLike,
    period: float,
    thrusts: ArrayLike,
    *,
    min_on_time: float,
    mode: str,
    level_on: float = 0.75,
    level_off: float = 0.25,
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

    Returns
    -------
    ndarray, shape (k, n)
        The module's ``OnTimeRequest`` for each row, s, exactly as Basilisk writes it
        (saturated thrusters at ``1.1 * period``). Basilisk's modules measure the period
        between calls and write zeros on the first two updates of a run started at
        ``t = 0``; those warm-up calls are run before the first row and dropped.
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

        def Reset(self, CurrentSimNanos: int) -> None:
            self.k = 0

        def UpdateState(self, CurrentSimNanos: int) -> None:
            self.payload.thrForce = feed[min(self.k, len(feed) - 1)].tolist()
            self.msg.write(self.payload, CurrentSimNanos, self.moduleID)
            self.k += 1

    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("firing")
    proc.addTask(sim.CreateNewTask("firing", _nanos(period)))
    feeder = Feeder()
    if mode == "schmitt":
        module = thrFiringSchmitt.thrFiringSchmitt()
        module.level_on = float(level_on)
        module.level_off = float(level_off)
    else:
        module = thrFiringRemainder.thrFiringRemainder()
    module.thrMinFireTime = float(min_on_time)
    module.baseThrustState = 0
    payload = messaging.THRArrayConfigMsgPayload()
    payload.numThrusters = fmax.size
    for i in range(fmax.size):
        thr = messaging.THRConfigMsgPayload()
        thr.maxThrust = float(fmax[i])
        messaging.ThrustConfigArray_setitem(payload.thrusters, i, thr)
    conf = messaging.THRArrayConfigMsg().write(payload)
    module.thrConfInMsg.subscribeTo(conf)
    module.thrForceInMsg.subscribeTo(feeder.msg)
    recorder = module.onTimeOutMsg.recorder()
    sim.AddModelToTask("firing", feeder, None, 20)
    sim.AddModelToTask("firing", module, None, 10)
    sim.AddModelToTask("firing", recorder, None, 0)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(_nanos(period) * (len(feed) - 1))
    sim.ExecuteSimulation()
    out = np.array(recorder.OnTimeRequest)[:, : fmax.size]
    return out[warmup:]


# ------------------------------------------------------------------------ scenarios
@dataclass
class BasiliskRun:
    """A manoeuvre flown in Basilisk, measured as the harness measures its runs.

    Attributes
    ----------
    allocator : str
        Registered allocator name.
    times : ndarray, shape (k,)
        Control times, s (state sampled at the start of each period, then the end).
    attitude_error_deg, position_error_m : ndarray, shape (k,)
        Error to the target at those times.
    fuel_Ns : float
        Total impulse commanded to the thrusters, ``sum(f_max * on_time)``, N·s.
    final_attitude_error_deg, final_position_error_m : float
        At the end of the run.
    settling_time_s : float or None
        First control time from which both errors stay within the scenario's
        thresholds to the end; None if it never settles.
    statuses : dict
        Allocation counts by status.
    allocate_time_us_median : float
        Median wall-clock time of ``allocate()``, µs.
    wall_time_s : float
        Wall-clock time of the whole Basilisk run, s.
    """

    allocator: str
    times: FloatArray
    attitude_error_deg: FloatArray
    position_error_m: FloatArray
    fuel_Ns: float
    final_attitude_error_deg: float
    final_position_error_m: float
    settling_time_s: float | None
    statuses: dict[str, int] = field(default_factory=dict)
    allocate_time_us_median: float = float("nan")
    wall_time_s: float = float("nan")


def _settling_time(
    times: FloatArray, att: FloatArray, pos: FloatArray, att_tol: float, pos_tol: float
) -> float | None:
    inside = (att <= att_tol) & (pos <= pos_tol)
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(times[0] if outside.size == 0 else times[outside[-1] + 1])


def run_scenario(
    scenario: Any,
    allocator_name: str,
    *,
    options: Mapping[str, Any] | None = None,
    dynamics_step: float | None = None,
    guidance: bool = False,
) -> BasiliskRun:
    """Fly a harness scenario in Basilisk with one allocator.

    The spacecraft is Basilisk's rigid ``spacecraft`` hub (no gravity, no disturbance)
    with ``scenario.body``'s mass and inertia, its centre of mass at ``body.com`` (or the
    layout's) in the layout's frame; the thrusters are :func:`thruster_effector` of the
    true thrusters (``scenario.thrusters`` or the layout) with the scenario's minimum
    on-time; every control period a :func:`controller_module` with the scenario's
    :class:`~thrustalloc.sim.PDController` feeds an :func:`allocator_module` whose
    :class:`~thrustalloc.pulses.PulseModulator` has the scenario's ``pulses`` options
    (``mode="plain"`` when the scenario asks for continuous thrust: Basilisk's thrusters
    only fire in pulses).

    Parameters
    ----------
    scenario : thrustalloc.sim.Scenario
        The manoeuvre. Thruster events and thrust scale factors are not supported here.
    allocator_name : str
        A registered allocator.
    options : mapping, optional
        Allocator options; default ``scenario.options.get(allocator_name, {})``.
    dynamics_step : float, optional
        Basilisk's integration step, s; default the scenario's.
    guidance : bool
        Close the loop through Basilisk's own guidance chain instead: ``simpleNav`` (no
        noise), ``inertial3D`` (the target attitude), ``attTrackingError`` and
        :func:`guidance_module`, rather than :func:`controller_module` on the true state.

    Returns
    -------
    BasiliskRun

    Notes
    -----
    Order within a time step: the spacecraft integrates up to ``t`` and writes its state,
    the controller and the allocator run on that state (at control times), and the
    thrusters take the new command with start time ``t``: the same zero-order hold as the
    harness. Basilisk switches a thruster on or off where its RK4 stages fall, so a
    pulse edge inside a dynamics step ``h`` moves by up to ``h/3``; the harness cuts its
    steps at the edges.
    """
    require_basilisk()
    from Basilisk.simulation import spacecraft
    from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass

    from thrustalloc.allocators import allocator as build_allocator
    from thrustalloc.sim.body import attitude_error_deg
    from thrustalloc.sim.controller import PDController

    if getattr(scenario, "events", ()):
        raise OptionError("run_scenario: thruster events are not supported in Basilisk runs")
    if getattr(scenario, "thrust_scale", None) is not None:
        raise OptionError("run_scenario: thrust_scale is not supported in Basilisk runs")
    layout: ThrusterConfig = scenario.layout
    true_thrusters: ThrusterConfig = scenario.thrusters or layout
    body = scenario.body
    period = float(scenario.control_period)
    h = float(dynamics_step if dynamics_step is not None else scenario.dynamics_step)
    steps = int(scenario.steps)
    opts = dict(options if options is not None else scenario.options.get(allocator_name, {}))
    pulses = dict(scenario.pulses) if scenario.pulses is not None else {"mode": "plain"}
    alloc = build_allocator(allocator_name, layout, **opts)
    modulator = PulseModulator(layout.f_max, period, **pulses)
    controller = PDController(
        body, scenario.target_attitude, scenario.target_position, scenario.gains
    )

    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("thrustalloc")
    proc.addTask(sim.CreateNewTask("dynamics", _nanos(h)), 300)
    proc.addTask(sim.CreateNewTask("control", _nanos(period)), 200)
    proc.addTask(sim.CreateNewTask("thrusters", _nanos(h)), 100)

    sc = spacecraft.Spacecraft()
    sc.ModelTag = "spacecraft"
    sc.hub.mHub = float(body.mass)
    com = true_thrusters.com if body.com is None else body.com
    sc.hub.r_BcB_B = [[float(v)] for v in com]
    sc.hub.IHubPntBc_B = [[float(v) for v in row] for row in body.inertia]
    init = scenario.initial
    sc.hub.r_CN_NInit = [[float(v)] for v in init.position]
    sc.hub.v_CN_NInit = [[float(v)] for v in init.velocity]
    sc.hub.sigma_BNInit = [[float(v)] for v in RigidBodyKinematics.EP2MRP(init.attitude)]
    sc.hub.omega_BN_BInit = [[float(v)] for v in init.rate]
    sim.AddModelToTask("dynamics", sc)

    t_min = pulses.get("min_on_time", 0.0)
    thrusters = thruster_effector(true_thrusters, min_on_time=t_min)
    sc.addDynamicEffector(thrusters)
    sim.AddModelToTask("thrusters", thrusters)

    if guidance:
        from Basilisk.fswAlgorithms import attTrackingError, inertial3D
        from Basilisk.simulation import simpleNav

        nav = simpleNav.SimpleNav()
        nav.ModelTag = "navigation"
        nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
        reference = inertial3D.inertial3D()
        reference.ModelTag = "reference"
        reference.sigma_R0N = [
            float(v) for v in RigidBodyKinematics.EP2MRP(scenario.target_attitude)
        ]
        tracking = attTrackingError.attTrackingError()
        tracking.ModelTag = "tracking"
        tracking.attNavInMsg.subscribeTo(nav.attOutMsg)
        tracking.attRefInMsg.subscribeTo(reference.attRefOutMsg)
        ctrl = guidance_module(body, scenario.target_position, scenario.gains)
        ctrl.attGuidInMsg.subscribeTo(tracking.attGuidOutMsg)
        ctrl.transNavInMsg.subscribeTo(nav.transOutMsg)
        ctrl.attNavInMsg.subscribeTo(nav.attOutMsg)
        sim.AddModelToTask("control", nav, None, 50)
        sim.AddModelToTask("control", reference, None, 40)
        sim.AddModelToTask("control", tracking, None, 30)
    else:
        ctrl = controller_module(controller)
        ctrl.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    amod = allocator_module(alloc, modulator, record=True)
    amod.cmdTorqueInMsg.subscribeTo(ctrl.cmdTorqueOutMsg)
    amod.cmdForceInMsg.subscribeTo(ctrl.cmdForceOutMsg)
    thrusters.cmdsInMsg.subscribeTo(amod.onTimeOutMsg)
    sim.AddModelToTask("control", ctrl, None, 20)
    sim.AddModelToTask("control", amod, None, 10)
    state_log = sc.scStateOutMsg.recorder(_nanos(period))
    sim.AddModelToTask("control", state_log, None, 5)

    t0 = time.perf_counter()
    sim.InitializeSimulation()
    sim.ConfigureStopTime(_nanos(period) * steps)
    sim.ExecuteSimulation()
    wall = time.perf_counter() - t0

    times = np.asarray(state_log.times(), dtype=float) / _NS
    sigma = np.asarray(state_log.sigma_BN, dtype=float)
    quats = np.array([RigidBodyKinematics.MRP2EP(s) for s in sigma])
    att = attitude_error_deg(quats, scenario.target_attitude)
    pos = np.linalg.norm(np.asarray(state_log.r_CN_N) - scenario.target_position, axis=1)
    records = amod.records[:steps]
    fuel = float(sum(np.sum(r.on_times * true_thrusters.f_max) for r in records))
    settling = _settling_time(
        times, att, pos, scenario.settling.attitude_deg, scenario.settling.position_m
    )
    return BasiliskRun(
        allocator=allocator_name,
        times=times,
        attitude_error_deg=att,
        position_error_m=pos,
        fuel_Ns=fuel,
        final_attitude_error_deg=float(att[-1]),
        final_position_error_m=float(pos[-1]),
        settling_time_s=settling,
        statuses=dict(Counter(r.status for r in records)),
        allocate_time_us_median=float(np.median([r.allocate_time for r in records]) * 1e6),
        wall_time_s=wall,
    )

"""The plant: a rigid body pushed by thrusters.

The quaternion helpers the plant and the controllers use live in
:mod:`thrustalloc.sim.attitude`; this module re-exports them, so
``from thrustalloc.sim.body import quat_mul`` still works.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import ACTIVE_RTOL
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.numeric import number, real_array
from thrustalloc.sim.attitude import (
    attitude_error_deg,
    finite_array,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_to_matrix,
)

__all__ = [
    "DEFAULT_INERTIA",
    "DEFAULT_MASS",
    "Plant",
    "RigidBody",
    "State",
    "attitude_error_deg",
    "kernel_load_time",
    "quat_conj",
    "quat_from_axis_angle",
    "quat_mul",
    "quat_to_matrix",
]

FloatArray = NDArray[np.float64]

#: Mass of the default body, kg.
DEFAULT_MASS = 50.0

#: Inertia of the default body about its centre of mass, kg·m²: a uniform 50 kg box of
#: 0.8 x 0.4 x 0.4 m, the envelope of the paper16 thrusters (x at ±0.4 m, y at ±0.2 m),
#: ``m (b² + c²) / 12`` per axis.
DEFAULT_INERTIA = np.diag(
    [
        DEFAULT_MASS * (0.4**2 + 0.4**2) / 12,
        DEFAULT_MASS * (0.8**2 + 0.4**2) / 12,
        DEFAULT_MASS * (0.8**2 + 0.4**2) / 12,
    ]
)


# ---------------------------------------------------------------------- body
@dataclass(frozen=True, eq=False)
class RigidBody:
    """Mass properties of the spacecraft.

    Attributes
    ----------
    mass : float
        kg, > 0.
    inertia : ndarray, shape (3, 3)
        About the centre of mass, body frame, kg·m²; symmetric positive definite. A
        sequence of 3 numbers is taken as the diagonal.
    com : ndarray, shape (3,), or None
        The true centre of mass in the layout's frame, m; None means the layout's own
        ``com`` (what the allocator assumes).

    Examples
    --------
    >>> from thrustalloc.sim import RigidBody
    >>> body = RigidBody(mass=50.0, inertia=[[2.0, 0, 0], [0, 3.0, 0], [0, 0, 3.0]])
    >>> body.mass, body.inertia.diagonal().tolist()
    (50.0, [2.0, 3.0, 3.0])
    """

    mass: float = DEFAULT_MASS
    inertia: FloatArray = field(default_factory=lambda: DEFAULT_INERTIA.copy())
    com: FloatArray | None = None

    def __post_init__(self) -> None:
        m = self.mass
        if not 0 < number(m, "mass (kg)", ConfigError, allow_inf=True, allow_nan=True) < math.inf:
            raise ConfigError(f"mass: expected a positive number of kg, found {m!r}")
        J = real_array(self.inertia, "inertia", ConfigError)
        if J.shape == (3,):
            J = np.diag(J)
        J = finite_array(J, (3, 3), "inertia")
        if not np.allclose(J, J.T, rtol=1e-9, atol=1e-12 * float(np.abs(J).max() or 1)):
            raise ConfigError(f"inertia: must be symmetric, found {J.tolist()}")
        if np.linalg.eigvalsh(J).min() <= 0:
            raise ConfigError(f"inertia: must be positive definite (kg·m²), found {J.tolist()}")
        object.__setattr__(self, "mass", float(m))
        object.__setattr__(self, "inertia", J)
        if self.com is not None:
            object.__setattr__(self, "com", finite_array(self.com, (3,), "com"))


@dataclass(frozen=True)
class State:
    """What a controller sees each control step (every array in SI units).

    Attributes
    ----------
    position, velocity : ndarray, shape (3,)
        Centre of mass, inertial frame, m and m/s.
    attitude : ndarray, shape (4,)
        Unit quaternion ``[w, x, y, z]``, body to inertial.
    rate : ndarray, shape (3,)
        Angular rate, body frame, rad/s.

    Examples
    --------
    >>> import numpy as np
    >>> from thrustalloc.sim import State
    >>> s = State(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    >>> s.attitude.tolist()  # [w, x, y, z]: no rotation
    [1.0, 0.0, 0.0, 0.0]
    """

    position: FloatArray
    velocity: FloatArray
    attitude: FloatArray
    rate: FloatArray

    @classmethod
    def from_vector(cls, x: FloatArray) -> State:
        """The state of a 13-vector ``[r, v, q, w]``."""
        return cls(x[0:3].copy(), x[3:6].copy(), x[6:10].copy(), x[10:13].copy())

    def vector(self) -> FloatArray:
        """The 13-vector ``[r, v, q, w]``."""
        return np.concatenate([self.position, self.velocity, self.attitude, self.rate])


_WARM: dict[str, float] = {}


def kernel_load_time() -> float:
    """Seconds the first run in this process spent compiling the kernel.

    That is, compiling the integration kernel or loading it from numba's on-disk cache;
    0 before the first run, and without numba.
    """
    return _WARM.get("seconds", 0.0) + _WARM.get("env", 0.0)


def _warm_up(kernel: Any, env: FloatArray | None = None) -> float:
    """Call ``kernel`` once on a dummy state; return the seconds taken the first time."""
    key = "seconds" if env is None else "env"
    if key in _WARM:
        return 0.0
    import time

    from thrustalloc.sim import _kernel
    from thrustalloc.solvers.jitcache import compile_notice

    t0 = time.perf_counter()
    x = np.zeros(13)
    x[6] = 1.0
    args = (np.full(1, 1e-3), np.zeros((1, 6)), 1e-3, 1.0, np.eye(3), np.eye(3))
    label = "sim" if env is None else "sim-environment"
    with compile_notice(label, _kernel.__file__, "the rigid-body integrator", 5):
        if env is None:
            kernel(x, *args)
        else:
            kernel(x, 0.0, *args, np.zeros_like(env))
    _WARM[key] = time.perf_counter() - t0
    return _WARM[key]


class Plant:
    """A rigid body and its thrusters, advanced one control period at a time.

    Within a period each thruster ``i`` fires at ``level_i`` from the start of the
    period for ``on_time_i`` seconds and is off after (continuous thrust: the thrust
    itself for the whole period). Failures override this from their time on: a thruster
    failed off gives 0 N, one stuck on gives its stuck thrust for the rest of the run.

    Parameters
    ----------
    thrusters : ThrusterConfig
        The thrusters as they really are (positions, directions, limits).
    body : RigidBody
        Mass properties; ``body.com`` (or the layout's ``com``) is the true centre of
        mass about which the torques act.
    dynamics_step : float
        Longest RK4 step, s.
    thrust_scale : array_like, shape (n,), optional
        Each thruster's true thrust over its command (1 = exact).
    compiled : bool
        Use the numba-compiled kernel (when numba is installed).
    environment : thrustalloc.sim.plant.Environment, optional
        An orbit (the position then is Hill-frame relative) and disturbances, integrated
        inside every RK4 stage; :meth:`advance` then needs the period's start time ``t``.
    errors : thrustalloc.sim.plant.ExecutionErrors, optional
        Execution errors drawn per firing (every period, for each thruster that fires);
        a thrust made negative by them gives 0 N (a thruster cannot pull).
    response : thrustalloc.sim.plant.ThrusterResponse, optional
        First-order rise and fall, and the minimum impulse bit.

    Notes
    -----
    Without ``environment``, ``errors`` and ``response`` (or with exact ones) the plant
    integrates as it always has, to the bit. The time constants and the execution errors
    act on the true thrusters; the impulse :meth:`advance` returns is what they gave.
    """

    def __init__(
        self,
        thrusters: ThrusterConfig,
        body: RigidBody,
        dynamics_step: float,
        thrust_scale: ArrayLike | None = None,
        compiled: bool = True,
        *,
        environment: Any = None,
        errors: Any = None,
        response: Any = None,
    ) -> None:
        from thrustalloc.sim import _kernel  # numba is imported here, on first use

        self.thrusters = thrusters
        self.body = body
        self.dt = float(dynamics_step)
        com = thrusters.com if body.com is None else body.com
        arms = thrusters.positions - com
        torque = np.cross(arms, thrusters.directions).T
        scale = np.ones(thrusters.n) if thrust_scale is None else np.asarray(thrust_scale, float)
        if scale.shape != (thrusters.n,) or not np.all(np.isfinite(scale)) or scale.min() < 0:
            raise ConfigError(
                f"thrust_scale: expected {thrusters.n} finite non-negative factors, "
                f"found {scale.tolist()}"
            )
        #: Wrench of unit commands about the true centre of mass, shape (6, n).
        self.D = np.vstack([torque, thrusters.directions.T]) * scale
        self.J = np.ascontiguousarray(body.inertia, dtype=float)
        self.Jinv = np.linalg.inv(self.J)
        self.scale = scale
        #: The kernel's environment vector, or None (free space, no disturbance).
        self.env = None if environment is None else environment.vector()
        self._kernel: Any = (
            _kernel.integrate_segments if self.env is None else _kernel.integrate_segments_env
        )
        if not compiled and hasattr(self._kernel, "py_func"):
            self._kernel = self._kernel.py_func
        self.compiled = compiled and _kernel.COMPILED
        #: Seconds this plant spent compiling the kernel (0 unless it was the first).
        self.compile_time = _warm_up(self._kernel, self.env) if self.compiled else 0.0
        #: Thrusters failed so far: index -> thrust they give (0 off, F stuck).
        self.overrides: dict[int, float] = {}
        self.errors = None if errors is None or errors.exact else errors.sampler(thrusters, com)
        self.response = None if response is None or response.ideal else response.state(thrusters.n)

    def segments(
        self,
        levels: FloatArray,
        on_times: FloatArray,
        period: float,
        events: list[tuple[float, int, float]] = (),  # type: ignore[assignment]
    ) -> tuple[FloatArray, FloatArray]:
        """Durations (k,) and thrusts (k, n) of the constant-thrust pieces of a period.

        ``events`` are failures inside this period as ``(offset_s, index, thrust)``.
        """
        if not events and not self.overrides and np.all(on_times >= period):
            return np.array([period]), levels[None, :].copy()  # continuous: one piece
        levels = levels.copy()
        on = on_times.copy()
        for i, value in self.overrides.items():
            levels[i], on[i] = value, period
        cuts = [0.0, period]
        cuts += [float(t) for t in on if 0.0 < t < period]
        cuts += [off for off, _, _ in events if 0.0 < off < period]
        edges = np.unique(np.asarray(cuts))
        mids = 0.5 * (edges[:-1] + edges[1:])
        thrusts = np.where(mids[:, None] < on[None, :], levels[None, :], 0.0)
        for off, i, value in events:
            thrusts[mids >= off, i] = value
        return np.diff(edges), thrusts

    def advance(
        self,
        x: FloatArray,
        levels: FloatArray,
        on_times: FloatArray,
        period: float,
        events: list[tuple[float, int, float]] = (),  # type: ignore[assignment]
        t: float | None = None,
    ) -> FloatArray:
        """Advance state ``x`` (13,) in place by one period starting at time ``t`` (s).

        In order: the minimum impulse bit drops commands a shut valve ignores, execution
        errors perturb the thrust and direction of each firing, failures override, and
        the first-order response shapes the thrust.

        Returns
        -------
        ndarray, shape (n,)
            Each thruster's impulse over the period (true thrust times time), N·s.

        Raises
        ------
        OptionError
            A plant with an environment called without ``t``.
        """
        if self.env is not None and t is None:
            raise OptionError(
                "Plant.advance: this plant has an environment (an orbit turns, disturbances "
                "depend on time): pass t=<start of the period, s>"
            )
        D = self.D
        if self.response is not None:
            on_times = self.response.gate(levels, on_times, period)
        if self.errors is not None:
            firing = (on_times > 0.0) & (levels > ACTIVE_RTOL * self.thrusters.f_max)
            levels, D_true = self.errors.draw(levels, firing)
            levels = np.maximum(levels, 0.0)
            D = D_true * self.scale
        durations, thrusts = self.segments(levels, on_times, period, events)
        for off, i, value in events:
            if off < period:
                self.overrides[i] = value
        if self.response is not None:
            durations, thrusts = self.response.shape(durations, thrusts, self.dt)
        wrenches = np.ascontiguousarray(thrusts @ D.T)
        args = (durations, wrenches, self.dt, self.body.mass, self.J, self.Jinv)
        if self.env is None:
            self._kernel(x, *args)
        else:
            self._kernel(x, float(t), *args, self.env)
        return (durations @ thrusts) * self.scale

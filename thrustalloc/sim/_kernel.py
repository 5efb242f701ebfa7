r"""The rigid-body integration kernel: fixed-step RK4 over piecewise-constant wrenches.

The state vector has 13 entries, all in SI units::

    x[0:3]    position of the centre of mass, inertial frame, m
    x[3:6]    velocity, inertial frame, m/s
    x[6:10]   attitude quaternion [w, x, y, z], body to inertial (v_I = R(q) v_B)
    x[10:13]  angular rate, body frame, rad/s

The equations of motion, with the wrench ``[tau_B, f_B]`` in the body frame about the
centre of mass:

.. math::

    \dot r = v,\quad \dot v = R(q) f_B / m,\quad
    \dot q = \tfrac12\, q \otimes (0, \omega),\quad
    \dot\omega = J^{-1} (\tau_B - \omega \times J \omega)

:func:`integrate_segments` advances the state over a control period made of segments
of constant wrench; each segment is cut into the fewest equal RK4 steps no longer than
the dynamics step, and the quaternion is normalised after each step. The functions are
compiled by numba when it is installed (this module is imported on first use, never
by ``import thrustalloc``; the machine code is cached on disk, so only the very first
run compiles); without numba they run as plain Python, with the same results, about
two orders of magnitude slower. ``integrate_segments.py_func`` is the uncompiled
function.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is part of the sim extra
    numba = None

__all__ = [
    "COMPILED",
    "ENV_SIZE",
    "STATE_SIZE",
    "gravity_gradient",
    "hill_acceleration",
    "integrate_segments",
    "integrate_segments_env",
]

#: Length of the state vector.
STATE_SIZE = 13

#: True when the kernel is compiled by numba.
COMPILED = numba is not None

# The environment vector of :func:`integrate_segments_env` (built by
# :meth:`thrustalloc.sim.plant.Environment.vector`):
#: 0 no orbit (position inertial), 1 Clohessy-Wiltshire, 2 nonlinear relative motion.
ENV_HILL = 0
#: Mean motion n (rad/s) and radius R (m) of the reference orbit of the translation.
ENV_HILL_N, ENV_HILL_R = 1, 2
#: 1 when the gravity-gradient torque acts; its orbit's n (rad/s) and R (m).
ENV_GG, ENV_GG_N, ENV_GG_R = 3, 4, 5
#: Constant force in the translation frame (inertial, or Hill when ENV_HILL > 0), N.
ENV_FORCE = 6
#: Constant force in the body frame, N.
ENV_FORCE_B = 9
#: Constant torque in the body frame, N·m.
ENV_TORQUE_B = 12
#: Length of the environment vector.
ENV_SIZE = 15


def _jit(func: Callable[..., Any]) -> Callable[..., Any]:
    if numba is None:
        return func
    from thrustalloc.solvers.jitcache import njit  # cached outside the package folder

    return njit(cache=True)(func)


@_jit
def _deriv(x: Any, f: Any, tau: Any, mass: float, J: Any, Jinv: Any, out: Any) -> None:
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    fx, fy, fz = f[0], f[1], f[2]
    # R(q) f for a unit quaternion (normalised after every step)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = (r00 * fx + r01 * fy + r02 * fz) / mass
    out[4] = (r10 * fx + r11 * fy + r12 * fz) / mass
    out[5] = (r20 * fx + r21 * fy + r22 * fz) / mass
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy + qz * wx - qx * wz)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    hx = J[0, 0] * wx + J[0, 1] * wy + J[0, 2] * wz
    hy = J[1, 0] * wx + J[1, 1] * wy + J[1, 2] * wz
    hz = J[2, 0] * wx + J[2, 1] * wy + J[2, 2] * wz
    gx = tau[0] - (wy * hz - wz * hy)
    gy = tau[1] - (wz * hx - wx * hz)
    gz = tau[2] - (wx * hy - wy * hx)
    out[10] = Jinv[0, 0] * gx + Jinv[0, 1] * gy + Jinv[0, 2] * gz
    out[11] = Jinv[1, 0] * gx + Jinv[1, 1] * gy + Jinv[1, 2] * gz
    out[12] = Jinv[2, 0] * gx + Jinv[2, 1] * gy + Jinv[2, 2] * gz


@_jit
def integrate_segments(
    x: Any, durations: Any, wrenches: Any, dt: float, mass: float, J: Any, Jinv: Any
) -> int:
    """Advance ``x`` in place over consecutive segments of constant body wrench.

    Parameters
    ----------
    x : ndarray, shape (13,)
        The state (see the module docstring); overwritten with the state at the end.
    durations : ndarray, shape (k,)
        Length of each segment, s (0 skips the segment).
    wrenches : ndarray, shape (k, 6)
        Body-frame wrench ``[Tx, Ty, Tz, Fx, Fy, Fz]`` about the centre of mass during
        each segment, N·m and N.
    dt : float
        Longest RK4 step, s.
    mass : float
        Mass, kg.
    J, Jinv : ndarray, shape (3, 3)
        Inertia about the centre of mass (body frame), kg·m², and its inverse.

    Returns
    -------
    int
        Number of RK4 steps taken.
    """
    n = x.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    y = np.empty(n)
    steps = 0
    for s in range(durations.shape[0]):
        dur = durations[s]
        if dur <= 0.0:
            continue
        m = math.ceil(dur / dt * (1.0 - 1e-12))
        if m < 1:
            m = 1
        h = dur / m
        tau = wrenches[s, 0:3]
        f = wrenches[s, 3:6]
        for _ in range(m):
            _deriv(x, f, tau, mass, J, Jinv, k1)
            for i in range(n):
                y[i] = x[i] + 0.5 * h * k1[i]
            _deriv(y, f, tau, mass, J, Jinv, k2)
            for i in range(n):
                y[i] = x[i] + 0.5 * h * k2[i]
            _deriv(y, f, tau, mass, J, Jinv, k3)
            for i in range(n):
                y[i] = x[i] + h * k3[i]
            _deriv(y, f, tau, mass, J, Jinv, k4)
            for i in range(n):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            norm = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
            for i in range(6, 10):
                x[i] /= norm
            steps += 1
    return steps


@_jit
def hill_acceleration(model: float, n: float, R: float, x: Any, out: Any) -> None:
    r"""Acceleration in the Hill frame of a circular orbit, without thrust; ``out[0:3]``.

    ``x[0:6]`` is the position and velocity relative to the reference point in the Hill
    frame (x radial, y along-track, z orbit normal), m and m/s. ``model`` 1 is
    Clohessy-Wiltshire, :math:`\ddot x = 3n^2x + 2n\dot y,\ \ddot y = -2n\dot x,\
    \ddot z = -n^2 z`; ``model`` 2 the exact relative two-body motion with
    :math:`\mu = n^2R^3`, written with ``f = 1 - (R/|R + \rho|)^3`` (computed with
    ``expm1``/``log1p``, so that small separations keep full precision):
    :math:`\ddot x = 2n\dot y + n^2(R + x) f,\ \ddot y = -2n\dot x + n^2 y f,\
    \ddot z = -n^2 z (1 - f)`.
    """
    px, py, pz = x[0], x[1], x[2]
    vx, vy = x[3], x[4]
    n2 = n * n
    if model == 1.0:
        out[0] = 3.0 * n2 * px + 2.0 * n * vy
        out[1] = -2.0 * n * vx
        out[2] = -n2 * pz
        return
    q = (2.0 * px + (px * px + py * py + pz * pz) / R) / R
    f = -math.expm1(-1.5 * math.log1p(q))
    out[0] = 2.0 * n * vy + n2 * (R + px) * f
    out[1] = -2.0 * n * vx + n2 * py * f
    out[2] = -n2 * pz * (1.0 - f)


@_jit
def gravity_gradient(
    n: float, R: float, t: float, rho: Any, hill: bool, q: Any, J: Any, out: Any
) -> None:
    r"""Gravity-gradient torque in the body frame, N·m; ``out[0:3]``.

    The centre of mass is at :math:`r_N = R_z(nt)\,(R + \rho_x, \rho_y, \rho_z)` when
    ``hill`` (``rho`` the Hill-frame offset), else on the reference orbit,
    :math:`R (\cos nt, \sin nt, 0)`. With :math:`r_B = R(q)^T r_N`,
    :math:`\tau = 3\mu / |r|^5\; r_B \times J r_B`, :math:`\mu = n^2 R^3`.
    """
    c = math.cos(n * t)
    s = math.sin(n * t)
    if hill:
        hx, hy, hz = R + rho[0], rho[1], rho[2]
    else:
        hx, hy, hz = R, 0.0, 0.0
    nx = c * hx - s * hy
    ny = s * hx + c * hy
    nz = hz
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    # r_B = R(q)^T r_N
    bx = (1.0 - 2.0 * (qy * qy + qz * qz)) * nx + 2.0 * (qx * qy + qw * qz) * ny
    bx += 2.0 * (qx * qz - qw * qy) * nz
    by = 2.0 * (qx * qy - qw * qz) * nx + (1.0 - 2.0 * (qx * qx + qz * qz)) * ny
    by += 2.0 * (qy * qz + qw * qx) * nz
    bz = 2.0 * (qx * qz + qw * qy) * nx + 2.0 * (qy * qz - qw * qx) * ny
    bz += (1.0 - 2.0 * (qx * qx + qy * qy)) * nz
    r2 = bx * bx + by * by + bz * bz
    k = 3.0 * n * n * R * R * R / (r2 * r2 * math.sqrt(r2))
    jx = J[0, 0] * bx + J[0, 1] * by + J[0, 2] * bz
    jy = J[1, 0] * bx + J[1, 1] * by + J[1, 2] * bz
    jz = J[2, 0] * bx + J[2, 1] * by + J[2, 2] * bz
    out[0] = k * (by * jz - bz * jy)
    out[1] = k * (bz * jx - bx * jz)
    out[2] = k * (bx * jy - by * jx)


@_jit
def _deriv_env(
    t: float,
    x: Any,
    f: Any,
    tau: Any,
    mass: float,
    J: Any,
    Jinv: Any,
    env: Any,
    work: Any,
    out: Any,
) -> None:
    fb = work[0:3]
    tb = work[3:6]
    g = work[6:9]
    for i in range(3):
        fb[i] = f[i] + env[ENV_FORCE_B + i]
        tb[i] = tau[i] + env[ENV_TORQUE_B + i]
    hill = env[ENV_HILL] > 0.0
    if env[ENV_GG] > 0.0:
        gravity_gradient(env[ENV_GG_N], env[ENV_GG_R], t, x, hill, x[6:10], J, g)
        for i in range(3):
            tb[i] += g[i]
    _deriv(x, fb, tb, mass, J, Jinv, out)
    if hill:
        n = env[ENV_HILL_N]
        c = math.cos(n * t)
        s = math.sin(n * t)
        ax, ay = out[3], out[4]
        out[3] = c * ax + s * ay  # inertial to Hill: R_z(nt)^T
        out[4] = -s * ax + c * ay
        hill_acceleration(env[ENV_HILL], n, env[ENV_HILL_R], x, g)
        for i in range(3):
            out[3 + i] += g[i]
    for i in range(3):
        out[3 + i] += env[ENV_FORCE + i] / mass


@_jit
def integrate_segments_env(
    x: Any,
    t0: float,
    durations: Any,
    wrenches: Any,
    dt: float,
    mass: float,
    J: Any,
    Jinv: Any,
    env: Any,
) -> int:
    """:func:`integrate_segments` with an environment, from time ``t0`` (s).

    ``env`` (shape ``(ENV_SIZE,)``) adds the translation of a Hill frame (``x[0:6]`` then
    relative to the reference point, in the Hill frame; thrust is turned from inertial
    to Hill axes with the frame's angle ``n t``), the gravity-gradient torque, and
    constant forces and torques (see the ``ENV_*`` indices). Each RK4 step's time is
    ``t0`` plus the segments before it plus ``j h``, not a running sum, so no round-off
    builds up in the frame angle.
    """
    n = x.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    y = np.empty(n)
    work = np.empty(9)
    steps = 0
    start = t0
    for s in range(durations.shape[0]):
        dur = durations[s]
        if dur <= 0.0:
            continue
        m = math.ceil(dur / dt * (1.0 - 1e-12))
        if m < 1:
            m = 1
        h = dur / m
        tau = wrenches[s, 0:3]
        f = wrenches[s, 3:6]
        for j in range(m):
            t = start + j * h
            _deriv_env(t, x, f, tau, mass, J, Jinv, env, work, k1)
            for i in range(n):
                y[i] = x[i] + 0.5 * h * k1[i]
            _deriv_env(t + 0.5 * h, y, f, tau, mass, J, Jinv, env, work, k2)
            for i in range(n):
                y[i] = x[i] + 0.5 * h * k2[i]
            _deriv_env(t + 0.5 * h, y, f, tau, mass, J, Jinv, env, work, k3)
            for i in range(n):
                y[i] = x[i] + h * k3[i]
            _deriv_env(t + h, y, f, tau, mass, J, Jinv, env, work, k4)
            for i in range(n):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            norm = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
            for i in range(6, 10):
                x[i] /= norm
            steps += 1
        start += dur
    return steps

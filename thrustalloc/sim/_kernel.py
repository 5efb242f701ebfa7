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

__all__ = ["COMPILED", "STATE_SIZE", "integrate_segments"]

#: Length of the state vector.
STATE_SIZE = 13

#: True when the kernel is compiled by numba.
COMPILED = numba is not None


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

r"""Attitude: unit quaternions and the angle between two attitudes.

Quaternions are ``[w, x, y, z]`` (scalar first) and map body to inertial vectors,
``v_I = R(q) v_B``. Attitude error is the angle of the rotation between two attitudes,
:math:`2 \arccos |\langle q_1, q_2 \rangle|`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import ConfigError
from thrustalloc.numeric import real_array

__all__ = [
    "attitude_error_deg",
    "finite_array",
    "quat_conj",
    "quat_from_axis_angle",
    "quat_mul",
    "quat_to_matrix",
    "unit_quaternion",
]

FloatArray = NDArray[np.float64]


def finite_array(a: ArrayLike, shape: tuple[int, ...], what: str) -> FloatArray:
    """``a`` as a read-only float array of ``shape`` with finite entries.

    Raises
    ------
    ConfigError
        For another shape or a non-finite entry, naming ``what``.

    Examples
    --------
    >>> finite_array([1, 2, 3], (3,), "com").tolist()
    [1.0, 2.0, 3.0]
    """
    arr = real_array(a, what, ConfigError, shape=shape)
    arr.setflags(write=False)
    return arr


def quat_mul(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p ⊗ q`` of two ``[w, x, y, z]`` quaternions."""
    pw, px, py, pz = np.asarray(p, dtype=float)
    qw, qx, qy, qz = np.asarray(q, dtype=float)
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def quat_conj(q: ArrayLike) -> FloatArray:
    """Conjugate (the inverse of a unit quaternion)."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([w, -x, -y, -z])


def quat_from_axis_angle(axis: ArrayLike, angle: float) -> FloatArray:
    """Unit quaternion of a rotation by ``angle`` (rad) about ``axis`` (any length > 0)."""
    a = np.asarray(axis, dtype=float)
    norm = float(np.linalg.norm(a))
    if a.shape != (3,) or not norm > 0 or not math.isfinite(norm):
        raise ConfigError(f"rotation axis: expected a non-zero [x, y, z], found {a.tolist()}")
    s = math.sin(angle / 2) / norm
    return np.array([math.cos(angle / 2), a[0] * s, a[1] * s, a[2] * s])


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrix ``R(q)`` (body to inertial) of a unit quaternion."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def attitude_error_deg(q: ArrayLike, target: ArrayLike) -> FloatArray:
    """Angle between attitudes ``q`` (shape (4,) or (k, 4)) and ``target`` (4,), degrees.

    Computed as ``2 atan2(|v|, |w|)`` of the error quaternion ``target* ⊗ q``, which
    keeps full precision for small angles (``arccos`` of a dot product does not).
    """
    qa = np.atleast_2d(np.asarray(q, dtype=float))
    tw, tx, ty, tz = np.asarray(target, dtype=float)
    w, x, y, z = qa[:, 0], qa[:, 1], qa[:, 2], qa[:, 3]
    ew = tw * w + tx * x + ty * y + tz * z
    ex = tw * x - tx * w - ty * z + tz * y
    ey = tw * y + tx * z - ty * w - tz * x
    ez = tw * z - tx * y + ty * x - tz * w
    angle = np.degrees(2.0 * np.arctan2(np.sqrt(ex * ex + ey * ey + ez * ez), np.abs(ew)))
    return angle if np.ndim(q) > 1 else angle[0]


def unit_quaternion(q: ArrayLike, what: str, tol: float = 1e-6) -> FloatArray:
    """``q`` as a read-only unit quaternion; it must already have unit norm.

    Raises
    ------
    ConfigError
        For a shape other than (4,), non-finite entries or a norm off 1 by more than
        ``tol`` (nothing is normalised silently).
    """
    arr = finite_array(q, (4,), what)
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > tol:
        raise ConfigError(
            f"{what}: a quaternion [w, x, y, z] of unit norm is expected, found norm "
            f"{norm:.6g}; divide it by its norm"
        )
    return arr

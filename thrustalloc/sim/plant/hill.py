r"""Relative motion in the Hill frame of a circular reference orbit.

The Hill frame H moves with a reference point on a circular orbit of radius
:math:`R` about a body of gravitational parameter :math:`\mu`, with mean motion
:math:`n = \sqrt{\mu / R^3}`: x radial (away from the planet), y along-track,
z along the orbit normal. At ``t = 0`` its axes are those of the inertial frame N of
the simulation, so the frame angle is :math:`nt` about z:
:math:`v_H = R_z(nt)^T v_N`.

Two models of the motion of the spacecraft relative to the reference point (per unit
mass, thrust and disturbances aside):

``"cw"`` (Clohessy-Wiltshire, linear)
    .. math::

        \ddot x = 3n^2 x + 2n\dot y,\qquad \ddot y = -2n\dot x,\qquad \ddot z = -n^2 z

``"nonlinear"`` (exact relative two-body motion)
    .. math::

        \ddot\rho = -2\omega\times\dot\rho - \omega\times(\omega\times\rho)
                    - \mu\frac{R e_x + \rho}{|R e_x + \rho|^3} + \frac{\mu}{R^2} e_x,
        \qquad \omega = n e_z

The equations are evaluated by :func:`thrustalloc.sim._kernel.hill_acceleration`, the
code the integration kernel runs; :meth:`HillFrame.acceleration` calls its
uncompiled twin. :func:`cw_state` is the closed-form solution of the CW equations with a
constant acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.errors import ConfigError
from thrustalloc.numeric import number, real_vector3

__all__ = ["HILL_MODELS", "MU_EARTH", "HillFrame", "cw_state"]

FloatArray = NDArray[np.float64]

#: Gravitational parameter of the Earth, m³/s² (EGM2008 / WGS 84).
MU_EARTH = 3.986004418e14

#: The relative-motion models :class:`HillFrame` knows.
HILL_MODELS = ("cw", "nonlinear")

#: Radius of the default reference orbit, m: 400 km above the Earth's equatorial radius.
DEFAULT_RADIUS = 6_778_137.0


def positive(value: object, what: str, unit: str) -> float:
    """``value`` as a finite float > 0, or a :class:`ConfigError` naming ``what``."""
    v = number(value, f"{what} ({unit})", ConfigError, allow_inf=True, allow_nan=True)
    if not (0 < v < math.inf):
        raise ConfigError(f"{what}: expected a finite number of {unit} > 0, found {value!r}")
    return v


def uncompiled(func: object) -> object:
    """The uncompiled twin of a kernel function (no numba compile on a Python call)."""
    return getattr(func, "py_func", func)


def rotation_z(angle: float) -> FloatArray:
    """Rotation matrix about z by ``angle`` (rad), ``R_z(angle)``."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class HillFrame:
    """A circular reference orbit and the Hill frame that moves with it.

    Attributes
    ----------
    radius : float
        Orbit radius R, m (default 6 778 137 m: 400 km above the Earth's equator).
    mu : float
        Gravitational parameter of the central body, m³/s² (default the Earth's,
        :data:`MU_EARTH`).
    model : {"cw", "nonlinear"}
        Relative-motion model (module docstring); default ``"cw"``.

    Raises
    ------
    ConfigError
        A radius or ``mu`` that is not a finite number > 0, or an unknown model.

    Examples
    --------
    >>> orbit = HillFrame()
    >>> round(orbit.mean_motion, 7), round(orbit.period / 60, 2)  # rad/s, min
    (0.0011314, 92.56)
    >>> orbit.acceleration([10.0, 0.0, 0.0], [0.0, 0.0, 0.0]) + 0.0  # 3 n^2 x, radial
    array([3.83997151e-05, 0.00000000e+00, 0.00000000e+00])
    """

    radius: float = DEFAULT_RADIUS
    mu: float = MU_EARTH
    model: Literal["cw", "nonlinear"] = "cw"

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", positive(self.radius, "orbit radius", "m"))
        object.__setattr__(self, "mu", positive(self.mu, "orbit mu", "m³/s²"))
        if self.model not in HILL_MODELS:
            raise ConfigError(
                f"orbit model: unknown {self.model!r}; valid choices: "
                + ", ".join(repr(m) for m in HILL_MODELS)
            )

    @classmethod
    def from_mean_motion(
        cls, mean_motion: float, *, mu: float = MU_EARTH, model: str = "cw"
    ) -> HillFrame:
        """The orbit of mean motion ``n`` (rad/s) about a body of ``mu``: R = (mu/n²)^(1/3).

        Examples
        --------
        >>> round(HillFrame.from_mean_motion(0.001).radius)
        7359460
        """
        n = positive(mean_motion, "orbit mean_motion", "rad/s")
        mu_f = positive(mu, "orbit mu", "m³/s²")
        return cls(radius=(mu_f / (n * n)) ** (1.0 / 3.0), mu=mu_f, model=model)  # type: ignore[arg-type]

    @property
    def mean_motion(self) -> float:
        """Mean motion n = sqrt(mu / R³), rad/s."""
        return math.sqrt(self.mu / self.radius**3)

    @property
    def period(self) -> float:
        """Orbital period 2π/n, s."""
        return 2 * math.pi / self.mean_motion

    @property
    def model_code(self) -> float:
        """The model as the kernel's environment vector codes it (1 CW, 2 nonlinear)."""
        return 1.0 if self.model == "cw" else 2.0

    def acceleration(self, position: ArrayLike, velocity: ArrayLike) -> FloatArray:
        """Acceleration relative to the reference point, Hill frame, m/s² (no thrust).

        Parameters
        ----------
        position, velocity : array_like, shape (3,)
            Relative position (m) and velocity (m/s) in the Hill frame.

        Returns
        -------
        ndarray, shape (3,)
        """
        from thrustalloc.sim import _kernel

        x = np.concatenate(
            [real_vector3(position, "position"), real_vector3(velocity, "velocity")]
        )
        out = np.empty(3)
        uncompiled(_kernel.hill_acceleration)(  # type: ignore[operator]
            self.model_code, self.mean_motion, self.radius, x, out
        )
        return out

    def to_hill(self, t: float) -> FloatArray:
        """Matrix turning inertial components into Hill components at time ``t`` (s).

        ``v_H = to_hill(t) @ v_N`` with ``to_hill(t) = R_z(n t)^T``.
        """
        return rotation_z(self.mean_motion * float(t)).T

    def inertial_state(
        self, t: float, position: ArrayLike, velocity: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        r"""Position (m) and velocity (m/s) about the planet's centre, inertial frame.

        From the Hill-frame relative state at time ``t``:
        :math:`r_N = R_z(nt)(R e_x + \rho)`,
        :math:`v_N = R_z(nt)(\dot\rho + n e_z \times (R e_x + \rho))`.
        """
        r = np.array([self.radius, 0.0, 0.0]) + real_vector3(position, "position")
        v = real_vector3(velocity, "velocity") + np.cross([0.0, 0.0, self.mean_motion], r)
        rot = rotation_z(self.mean_motion * float(t))
        return rot @ r, rot @ v

    def hill_state(
        self, t: float, position: ArrayLike, velocity: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """The inverse of :meth:`inertial_state`: Hill-frame relative position and velocity.

        Examples
        --------
        >>> orbit = HillFrame()
        >>> r, v = orbit.inertial_state(100.0, [1.0, 2.0, 3.0], [0.1, 0.0, -0.1])
        >>> np.round(orbit.hill_state(100.0, r, v), 9).tolist()
        [[1.0, 2.0, 3.0], [0.1, 0.0, -0.1]]
        """
        rot = self.to_hill(t)
        r = rot @ real_vector3(position, "position")
        v = rot @ real_vector3(velocity, "velocity") - np.cross([0.0, 0.0, self.mean_motion], r)
        return r - np.array([self.radius, 0.0, 0.0]), v


def cw_state(
    n: float,
    t: float,
    position: ArrayLike,
    velocity: ArrayLike,
    acceleration: ArrayLike = (0.0, 0.0, 0.0),
) -> tuple[FloatArray, FloatArray]:
    r"""Closed-form Clohessy-Wiltshire state at time ``t`` under a constant acceleration.

    With :math:`c = \cos nt`, :math:`s = \sin nt` and the constant Hill-frame
    acceleration :math:`a`:

    .. math::

        x &= (4 - 3c)x_0 + \frac{s}{n}\dot x_0 + \frac{2(1 - c)}{n}\dot y_0
             + \frac{1 - c}{n^2}a_x + \frac{2(nt - s)}{n^2}a_y \\
        y &= 6(s - nt)x_0 + y_0 - \frac{2(1 - c)}{n}\dot x_0 + \frac{4s - 3nt}{n}\dot y_0
             - \frac{2(nt - s)}{n^2}a_x + \left(\frac{4(1 - c)}{n^2}
             - \frac{3t^2}{2}\right)a_y \\
        z &= c z_0 + \frac{s}{n}\dot z_0 + \frac{1 - c}{n^2}a_z

    and the velocity is their time derivative.

    Parameters
    ----------
    n : float
        Mean motion, rad/s.
    t : float
        Time since the initial state, s.
    position, velocity : array_like, shape (3,)
        Initial relative state in the Hill frame, m and m/s.
    acceleration : array_like, shape (3,)
        Constant acceleration in the Hill frame, m/s² (default none).

    Returns
    -------
    position, velocity : ndarray, shape (3,)

    Examples
    --------
    >>> n = HillFrame().mean_motion
    >>> r, v = cw_state(n, 2 * np.pi / n, [0.0, 0.0, 0.0], [0.0, 0.01, 0.0])
    >>> np.round(r, 3)  # a prograde push drifts backwards: -6 pi dy0 / n per orbit
    array([   0.   , -166.609,    0.   ])
    >>> round(-6 * np.pi * 0.01 / n, 3)
    -166.609
    """
    nn = positive(n, "mean motion", "rad/s")
    x0, y0, z0 = real_vector3(position, "position")
    u0, v0, w0 = real_vector3(velocity, "velocity")
    ax, ay, az = real_vector3(acceleration, "acceleration")
    t = float(t)
    nt = nn * t
    c, s = math.cos(nt), math.sin(nt)
    n2 = nn * nn
    x = (4 - 3 * c) * x0 + s / nn * u0 + 2 * (1 - c) / nn * v0 + (1 - c) / n2 * ax
    x += 2 * (nt - s) / n2 * ay
    y = 6 * (s - nt) * x0 + y0 - 2 * (1 - c) / nn * u0 + (4 * s - 3 * nt) / nn * v0
    y += -2 * (nt - s) / n2 * ax + (4 * (1 - c) / n2 - 1.5 * t * t) * ay
    z = c * z0 + s / nn * w0 + (1 - c) / n2 * az
    vx = 3 * nn * s * x0 + c * u0 + 2 * s * v0 + s / nn * ax + 2 * (1 - c) / nn * ay
    vy = 6 * nn * (c - 1) * x0 - 2 * s * u0 + (4 * c - 3) * v0 - 2 * (1 - c) / nn * ax
    vy += (4 * s / nn - 3 * t) * ay
    vz = -nn * s * z0 + c * w0 + s / nn * az
    return np.array([x, y, z]), np.array([vx, vy, vz])

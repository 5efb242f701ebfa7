r"""Real thrusters: execution errors per firing, first-order rise and fall, minimum impulse bit.

Execution errors (:class:`ExecutionErrors`)
    The paper's model (Yue & Duan 2011, section 2; the ``additive``, ``proportional`` and
    ``direction`` models of :mod:`thrustalloc.execution_errors`), drawn once per firing:
    each thruster that fires in a control period (thrust above
    ``ACTIVE_RTOL * f_max`` and on-time > 0) gives

    .. math:: F_i' = F_i (1 + \epsilon_i) + \delta F_i, \qquad
              \epsilon_i \sim N(0, \sigma_r^2),\ \delta F_i \sim N(0, \sigma^2)

    along :math:`e_i'`, its direction tilted by exactly ``angle`` towards an azimuth
    :math:`\phi_i \sim U(0, 2\pi)` about it (the misalignment cone of the ``direction``
    model, with the same reference axes). With one of the three sizes non-zero, the
    wrench error :math:`D F - D' F'` has the mean square that
    :func:`thrustalloc.execution_errors.predicted_mean_square` gives (for ``sigma``:
    :math:`\sigma^2\,\mathrm{CDOP}^2` of the firing thrusters), and the draws follow the
    same random stream as :func:`thrustalloc.execution_errors.sample_errors` (tested).

Response (:class:`ThrusterResponse`)
    A valve command (thrust :math:`c` while open, 0 once shut) reaches the spacecraft
    through a first-order lag, :math:`\dot F = (c - F) / \tau` with
    :math:`\tau = \tau_{rise}` while :math:`F < c` and :math:`\tau_{fall}` while
    :math:`F > c`, carried across control periods. A pulse of length :math:`T` from rest
    delivers :math:`c\,[T - \tau_r (1 - e^{-T/\tau_r})]` while open and
    :math:`F(T)\,\tau_f` of tail after it shuts. A command whose impulse
    :math:`c\,T` is below the minimum impulse bit is not fired, unless the valve is
    still open from the period before (then it shuts after the shorter time), as
    Basilisk's ``thrusterDynamicEffector`` treats its ``MinOnTime``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import ACTIVE_RTOL
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.numeric import number

__all__ = ["ErrorSampler", "ExecutionErrors", "ResponseState", "ThrusterResponse"]

FloatArray = NDArray[np.float64]

#: Sub-steps of a time constant after which a first-order response counts as settled
#: (e^-40 ~ 4e-18): the rest of a segment is one piece of its exact mean thrust.
SETTLED = 40.0


def non_negative(value: object, what: str, unit: str) -> float:
    """``value`` as a finite float >= 0, or a :class:`ConfigError` naming ``what``."""
    v = number(value, f"{what} ({unit})", ConfigError, allow_inf=True, allow_nan=True)
    if not (0 <= v < math.inf):
        raise ConfigError(f"{what}: expected a finite number of {unit} >= 0, found {value!r}")
    return v


# ---------------------------------------------------------------------- execution errors
@dataclass(frozen=True)
class ExecutionErrors:
    """The paper's execution-error model, drawn once per firing (module docstring).

    Attributes
    ----------
    sigma : float
        Standard deviation of the additive thrust error, N (default 0).
    relative : float
        Standard deviation of the proportional thrust error, a fraction (0.01 is 1 %;
        default 0).
    angle : float
        Misalignment: every firing's direction is tilted by exactly this angle, rad
        (default 0).
    seed : int
        Seed of the random stream (default 0): the same seed gives the same errors.

    Raises
    ------
    ConfigError
        A size that is not a finite number >= 0, an angle above pi/2, or a seed that is
        not an integer >= 0.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> cfg = ta.load_config("paper16")
    >>> sampler = ExecutionErrors(sigma=1e-3, seed=1).sampler(cfg)
    >>> thrusts, D = sampler.draw(np.full(16, 0.02), np.arange(16) < 2)
    >>> np.round(thrusts[:3], 5)  # only the two firing thrusters are off their command
    array([0.02035, 0.02082, 0.02   ])
    """

    sigma: float = 0.0
    relative: float = 0.0
    angle: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", non_negative(self.sigma, "errors sigma", "N"))
        object.__setattr__(self, "relative", non_negative(self.relative, "errors relative", "1"))
        object.__setattr__(self, "angle", non_negative(self.angle, "errors angle", "rad"))
        if self.angle > math.pi / 2:
            raise ConfigError(f"errors angle: expected at most pi/2 rad, found {self.angle!r}")
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ConfigError(f"errors seed: expected an integer >= 0, found {s!r}")

    @property
    def exact(self) -> bool:
        """True when every size is zero (the thrusters do what they are told)."""
        return self.sigma == 0.0 and self.relative == 0.0 and self.angle == 0.0

    def sampler(
        self, thrusters: ThrusterConfig, com: ArrayLike | None = None, seed: object = None
    ) -> ErrorSampler:
        """An :class:`ErrorSampler` for these thrusters (torque arms about ``com``).

        ``com`` defaults to the layout's; ``seed`` (anything ``numpy.random.default_rng``
        takes) overrides :attr:`seed`, e.g. ``[seed, run]`` for run ``run`` of a campaign.
        """
        return ErrorSampler(self, thrusters, com, self.seed if seed is None else seed)


class ErrorSampler:
    """Draws :class:`ExecutionErrors` for one layout, firing after firing.

    Parameters
    ----------
    errors : ExecutionErrors
        The model.
    thrusters : ThrusterConfig
        Positions, directions and limits of the real thrusters.
    com : array_like, shape (3,), optional
        Centre of mass the torques act about (default the layout's).
    seed : optional
        Seed of its generator (``numpy.random.default_rng``).
    """

    def __init__(
        self,
        errors: ExecutionErrors,
        thrusters: ThrusterConfig,
        com: ArrayLike | None = None,
        seed: object = 0,
    ) -> None:
        self.errors = errors
        self.thrusters = thrusters
        c = thrusters.com if com is None else np.asarray(com, dtype=float)
        self._arms = thrusters.positions - c
        e = thrusters.directions
        # the reference axes of the misalignment cone, as execution_errors.sample_errors has them
        p = np.cross(e, np.eye(3)[np.argmin(np.abs(e), axis=1)])
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        self._p, self._q = p, np.cross(e, p)
        self._D = self.wrench_matrix(e)
        self._D.setflags(write=False)
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Start the random stream again from its seed."""
        self.rng = np.random.default_rng(self._seed)

    def wrench_matrix(self, directions: ArrayLike) -> FloatArray:
        """``D'`` (6, n): the wrench of unit thrusts along ``directions`` (n, 3)."""
        d = np.asarray(directions, dtype=float)
        r = self._arms  # r x d written out: np.cross costs more than the rest of a draw
        out = np.empty((6, d.shape[0]))
        out[0] = r[:, 1] * d[:, 2] - r[:, 2] * d[:, 1]
        out[1] = r[:, 2] * d[:, 0] - r[:, 0] * d[:, 2]
        out[2] = r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0]
        out[3:] = d.T
        return out

    def draw(
        self, thrusts: ArrayLike, firing: ArrayLike | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """The thrusts and wrench matrix of one firing.

        Parameters
        ----------
        thrusts : array_like, shape (n,)
            Commanded thrust of each thruster while it fires, N.
        firing : array_like of bool, shape (n,), optional
            Which thrusters fire; default those above ``ACTIVE_RTOL * f_max``. The others
            keep their command and direction (they make no error).

        Returns
        -------
        thrusts : ndarray, shape (n,)
            ``F (1 + eps) + dF``, N; not clipped (the paper's linear model: a plant
            limits it at zero).
        D : ndarray, shape (6, n)
            ``[r_i x e_i'; e_i']`` about the centre of mass (read-only and shared between
            calls when ``angle`` is 0).
        """
        F = np.asarray(thrusts, dtype=float)
        n = self.thrusters.n
        if F.shape != (n,):
            raise ConfigError(f"thrusts: expected shape ({n},), found {F.shape}")
        mask = (
            self.thrusters.f_max * ACTIVE_RTOL < F
            if firing is None
            else np.asarray(firing, dtype=bool)
        )
        err = self.errors
        out = F.copy()
        if err.sigma > 0.0:
            out += err.sigma * self.rng.standard_normal(n) * mask
        if err.relative > 0.0:
            out += err.relative * self.rng.standard_normal(n) * (F * mask)
        if err.angle == 0.0:
            return out, self._D
        e = self.thrusters.directions
        phi = self.rng.uniform(0.0, 2 * np.pi, size=n)
        tilt = (math.cos(err.angle) - 1.0) * e + math.sin(err.angle) * (
            np.cos(phi)[:, None] * self._p + np.sin(phi)[:, None] * self._q
        )
        return out, self.wrench_matrix(e + tilt * mask[:, None])


# ---------------------------------------------------------------------- response
@dataclass(frozen=True)
class ThrusterResponse:
    """First-order rise and fall of the thrust, and the minimum impulse bit.

    Attributes
    ----------
    rise_time : float
        Time constant of the thrust rising towards its command, s (default 0: at once).
    fall_time : float
        Time constant of the thrust decaying after the valve shuts, s (default 0).
    min_impulse_bit : float
        Smallest commanded impulse (thrust x on-time) a closed valve opens for, N·s
        (default 0). A pulse of a 0.04 N thruster held for 20 ms is 8e-4 N·s.

    Raises
    ------
    ConfigError
        A value that is not a finite number >= 0.

    Examples
    --------
    A 50 ms pulse of 0.04 N from rest, then 50 ms shut:

    >>> r = ThrusterResponse(rise_time=0.01, fall_time=0.02).state(1)
    >>> durations, thrusts = r.shape([0.05, 0.05], [[0.04], [0.0]], 0.001)
    >>> open_part = 0.04 * (0.05 - 0.01 * (1 - np.exp(-5)))  # c [T - tau_r (1 - e^-T/tau_r)]
    >>> tail = 0.04 * (1 - np.exp(-5)) * 0.02 * (1 - np.exp(-2.5))  # F(T) tau_f (1 - e^-2.5)
    >>> bool(np.isclose(durations @ thrusts[:, 0], open_part + tail, rtol=1e-14))
    True
    """

    rise_time: float = 0.0
    fall_time: float = 0.0
    min_impulse_bit: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rise_time", non_negative(self.rise_time, "rise_time", "s"))
        object.__setattr__(self, "fall_time", non_negative(self.fall_time, "fall_time", "s"))
        object.__setattr__(
            self, "min_impulse_bit", non_negative(self.min_impulse_bit, "min_impulse_bit", "N·s")
        )

    @property
    def ideal(self) -> bool:
        """True when the thrusters respond at once and have no minimum impulse bit."""
        return self.rise_time == 0.0 and self.fall_time == 0.0 and self.min_impulse_bit == 0.0

    def state(self, n: int) -> ResponseState:
        """The per-thruster state of ``n`` thrusters at rest (thrust 0, valves shut)."""
        return ResponseState(self, n)


class ResponseState:
    """The thrust and valve of each thruster between control periods.

    Parameters
    ----------
    response : ThrusterResponse
    n : int
        Number of thrusters.
    """

    def __init__(self, response: ThrusterResponse, n: int) -> None:
        self.response = response
        #: Thrust at the end of the last period, N.
        self.thrust = np.zeros(n)
        #: Valve open at the end of the last period.
        self.open = np.zeros(n, dtype=bool)

    def gate(self, levels: ArrayLike, on_times: ArrayLike, period: float) -> FloatArray:
        """On-times after the minimum impulse bit: a closed valve ignores smaller commands.

        Updates :attr:`open` (a valve is open at the period's end when commanded for it all).
        """
        lv = np.asarray(levels, dtype=float)
        on = np.array(on_times, dtype=float)
        mib = self.response.min_impulse_bit
        if mib > 0.0:
            on[(lv * on < mib) & ~self.open] = 0.0
        self.open = (on >= period) & (lv > 0.0)
        return on

    def shape(
        self, durations: ArrayLike, thrusts: ArrayLike, dt: float
    ) -> tuple[FloatArray, FloatArray]:
        """The delivered thrust of commanded constant pieces, as shorter constant pieces.

        Parameters
        ----------
        durations : array_like, shape (k,)
            Lengths of the commanded pieces, s.
        thrusts : array_like, shape (k, n)
            Commanded thrust in each piece, N.
        dt : float
            Longest piece while the thrust still moves, s (the dynamics step).

        Returns
        -------
        durations, thrusts : ndarray, shapes (m,) and (m, n)
            Each piece's thrust is the exact mean of the first-order response over it, so
            every impulse is exact; :attr:`thrust` moves to the end of the last piece.
        """
        dur = np.asarray(durations, dtype=float)
        cmd = np.atleast_2d(np.asarray(thrusts, dtype=float))
        r = self.response
        if r.rise_time == 0.0 and r.fall_time == 0.0:
            if len(cmd):
                self.thrust = cmd[-1].copy()
            return dur, cmd
        out_d: list[FloatArray] = []
        out_f: list[FloatArray] = []
        F0 = self.thrust
        for d, c in zip(dur, cmd, strict=True):
            if d <= 0.0:
                continue
            tau = np.where(c > F0, r.rise_time, r.fall_time)
            pieces_d, pieces_f, F0 = _first_order(F0, c, tau, float(d), dt)
            out_d.append(pieces_d)
            out_f.append(pieces_f)
        self.thrust = F0
        if not out_d:
            return dur, cmd
        return np.concatenate(out_d), np.vstack(out_f)


def _first_order(
    F0: FloatArray, c: FloatArray, tau: FloatArray, d: float, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pieces of ``F(t) = c + (F0 - c) e^(-t/tau)`` over ``[0, d]``: lengths, means, F(d)."""
    live = tau > 0.0
    ts = np.where(live, tau, 1.0)
    m = max(1, math.ceil(d / dt * (1.0 - 1e-12)))
    h = d / m
    j = min(m, math.ceil(SETTLED * float(tau.max()) / h)) if live.any() else 0
    starts = np.arange(j) * h
    lengths = np.full(j, h)
    if j < m:
        starts = np.append(starts, j * h)
        lengths = np.append(lengths, d - j * h)
    decay = np.where(live, np.exp(-starts[:, None] / ts), starts[:, None] == 0.0)
    mean_frac = np.where(live, -np.expm1(-lengths[:, None] / ts) * ts / lengths[:, None], 0.0)
    means = c + (F0 - c) * decay * mean_frac
    end = c + (F0 - c) * np.where(live, np.exp(-d / ts), 0.0)
    return lengths, means, end

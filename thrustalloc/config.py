"""The thruster layout shared by every allocator: :class:`ThrusterConfig`.

Conventions (Yue & Duan 2011, section 1): the body frame has its origin at the centre
of mass; thruster ``i`` sits at ``d_i`` (m) and pushes along the unit vector ``e_i``
with thrust ``F_i`` (N). Its torque column is ``a_i = (d_i - com) x e_i`` and its force
column ``e_i``. ``A = [a_1 ... a_n]``, ``B = [e_1 ... e_n]`` and ``D = [A; B]`` maps
thrusts to the wrench ``C = [Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N). The check of a wrench
(:func:`as_wrench`) lives in :mod:`thrustalloc.wrench`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc._input import check_name, short
from thrustalloc.errors import ConfigError
from thrustalloc.numeric import real_array
from thrustalloc.wrench import WRENCH_LABELS, as_wrench, locked, wrench_and_size

__all__ = [
    "MAX_ARM",
    "MAX_SCALE",
    "UNIT_TOL",
    "WRENCH_LABELS",
    "ThrusterConfig",
    "as_wrench",
    "locked",
    "wrench_and_size",
]

FloatArray = NDArray[np.float64]

#: Allowed deviation of a direction's norm from 1; directions within it are normalised
#: (hand-written layout tables carry 3-4 decimals: ``[0.7071, 0.7071, 0]``).
UNIT_TOL = 1e-3
#: Largest ``f_max`` (N), and ``f_max`` times its torque arm (N·m), a layout may have:
#: every build (quadratic ones square these) stays well inside float64 (1.8e308).
MAX_SCALE = 1e100
#: Largest coordinate and torque arm, m: beyond about 1e9 m the torque rows of ``D``
#: drown its force rows (rank lost to round-off, 16-thruster layouts measured).
MAX_ARM = 1e6


def _readonly(a: ArrayLike, shape: tuple[int, ...], what: str) -> FloatArray:
    return locked(real_array(a, what, ConfigError, shape=shape))


def _limits(a: ArrayLike, n: int, what: str) -> FloatArray:
    """A thrust limit given as one number or one per thruster, as shape (n,)."""
    arr = real_array(a, what, ConfigError)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    return _readonly(arr, (n,), what)


def _check_scale(who: str, position: FloatArray, arm: FloatArray, f_max: float) -> None:
    """Refuse a thruster whose numbers would break a build (``MAX_ARM``, ``MAX_SCALE``)."""
    arm_len = float(np.max(np.abs(arm)))
    if not (float(np.max(np.abs(position))) <= MAX_ARM and arm_len <= MAX_ARM):
        raise ConfigError(
            f"{who}: position {position.tolist()} is too far from the centre of mass or "
            f"the origin for a torque arm (at most {MAX_ARM:g} m); give positions in m"
        )
    if not f_max * max(1.0, arm_len) <= MAX_SCALE:
        raise ConfigError(
            f"{who}: f_max = {f_max:g} N at an arm of {arm_len:g} m is beyond the scale a "
            f"build can use in float64 (f_max and f_max x arm at most {MAX_SCALE:g}); "
            "give thrusts in N and positions in m"
        )


def _label(names: Sequence[str], i: int) -> str:
    return f"thruster {names[i]!r} (#{i + 1})"


@dataclass(frozen=True, eq=False)
class ThrusterConfig:
    """An immutable thruster layout.

    Parameters
    ----------
    names : sequence of str
        Unique, non-empty thruster names.
    positions : array_like, shape (n, 3)
        Thruster positions in the body frame, m.
    directions : array_like, shape (n, 3)
        Unit thrust directions (the direction the thruster pushes the spacecraft). A
        direction whose norm is within ``UNIT_TOL`` (1e-3) of 1 is divided by its
        norm, so ``[0.7071, 0.7071, 0]`` is accepted and stored as the exact unit
        vector; a direction further off raises ``ConfigError``.
    f_max : array_like, shape (n,) or float
        Maximum thrust of each thruster, N.
    f_min : array_like, shape (n,) or float, default 0
        Minimum thrust when firing, N (thrusters only push: ``0 <= f_min < f_max``).
    com : array_like, shape (3,), default origin
        Centre of mass in the body frame, m. Torque arms are measured from it.

    Every number is a real finite float (``thrustalloc.numeric.real_array``), and
    the scale is bounded so that every build works: coordinates and torque arms at most
    ``MAX_ARM`` (1e6 m), ``f_max`` and ``f_max`` times its arm at most
    ``MAX_SCALE`` (1e100 N, N·m).

    Raises
    ------
    ConfigError
        One line naming the thruster and the field that is wrong.

    Notes
    -----
    All arrays are private copies that cannot be made writeable again (views of
    immutable bytes). Derived matrices ``A``, ``B`` and ``D`` are computed once and
    cached. A config pickles by its fields and is validated again when unpickled.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.ThrusterConfig(
    ...     names=["X+", "X-"],
    ...     positions=[[0, 0.5, 0], [0, -0.5, 0]],
    ...     directions=[[1, 0, 0], [-1, 0, 0]],
    ...     f_max=0.04,
    ... )
    >>> config.n, config.D[:, 0].tolist()  # torque about z from the 0.5 m arm, force along x
    (2, [0.0, 0.0, -0.5, 1.0, 0.0, 0.0])
    """

    names: tuple[str, ...]
    positions: FloatArray
    directions: FloatArray
    f_max: FloatArray
    f_min: FloatArray = field(default=0.0)  # type: ignore[assignment]
    com: FloatArray = field(default=(0.0, 0.0, 0.0))  # type: ignore[assignment]

    def __post_init__(self) -> None:
        names = tuple(self.names) if not isinstance(self.names, str) else (self.names,)
        n = len(names)
        if n == 0:
            raise ConfigError("thrusters: the list is empty; give at least one thruster")
        seen: dict[str, int] = {}
        for i, name in enumerate(names):
            check_name(name, f"thruster #{i + 1}", ConfigError)
            if name in seen:
                raise ConfigError(
                    f"thruster #{i + 1}: name {name!r} duplicates thruster #{seen[name] + 1}; "
                    "names must be unique"
                )
            seen[name] = i
        object.__setattr__(self, "names", names)
        pos = _readonly(self.positions, (n, 3), "positions")
        # a writable copy: near-unit directions are normalised below, then made read-only
        dirs = np.array(_readonly(self.directions, (n, 3), "directions"))
        f_max = _limits(self.f_max, n, "f_max")
        f_min = _limits(self.f_min, n, "f_min")
        com = _readonly(self.com, (3,), "com")
        if not float(np.max(np.abs(com))) <= MAX_ARM:
            raise ConfigError(
                f"com: {com.tolist()}: coordinates at most {MAX_ARM:g} m; give it in m"
            )
        with np.errstate(over="ignore", invalid="ignore"):
            arms = pos - com  # inf where a difference overflows: refused below
        for i in range(n):
            who = _label(names, i)
            _check_scale(who, pos[i], arms[i], float(f_max[i]))
            norm = float(np.linalg.norm(dirs[i]))
            if not abs(norm - 1.0) <= UNIT_TOL:
                raise ConfigError(
                    f"{who}: direction has norm {norm:.6g}, expected a unit vector within "
                    f"{UNIT_TOL:g} (divide it by its norm)"
                )
            if abs(norm - 1.0) > 1e-14:  # a unit vector to round-off is kept bit for bit
                dirs[i] /= norm
            if f_min[i] < 0:
                raise ConfigError(
                    f"{who}: f_min is {f_min[i]:g} N; thrusters only push, use f_min >= 0"
                )
            if not f_max[i] > f_min[i]:
                raise ConfigError(
                    f"{who}: f_max ({f_max[i]:g} N) must be greater than f_min ({f_min[i]:g} N)"
                )
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "directions", _readonly(dirs, (n, 3), "directions"))
        object.__setattr__(self, "f_max", f_max)
        object.__setattr__(self, "f_min", f_min)
        object.__setattr__(self, "com", com)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_matrices(
        cls,
        A: ArrayLike,
        B: ArrayLike,
        *,
        f_max: ArrayLike,
        f_min: ArrayLike = 0.0,
        names: Sequence[str] | None = None,
    ) -> ThrusterConfig:
        """Build a layout from its torque and force matrices alone.

        The paper gives only ``A`` and ``B``. Positions are derived as
        ``d_i = e_i x a_i``, the point on the thrust line closest to the centre of mass,
        which reproduces ``a_i = d_i x e_i`` exactly when ``a_i`` is perpendicular to
        ``e_i`` (true of any real thruster's torque column).

        Parameters
        ----------
        A, B : array_like, shape (3, n)
            Torque (N·m per N) and unit force columns.
        f_max, f_min : array_like or float
            Thrust limits, N.
        names : sequence of str, optional
            Defaults to ``T1 ... Tn``.

        Raises
        ------
        ConfigError
            If shapes differ, a column of ``B`` is not a unit vector, or a torque column
            has a component along its thrust direction (no position can produce it).
        """
        A_arr = real_array(A, "A", ConfigError)
        B_arr = real_array(B, "B", ConfigError)
        if A_arr.ndim != 2 or A_arr.shape[0] != 3 or A_arr.shape != B_arr.shape:
            raise ConfigError(
                f"A and B: expected two (3, n) matrices, found {A_arr.shape} and {B_arr.shape}"
            )
        n = A_arr.shape[1]
        names = tuple(names) if names is not None else tuple(f"T{i + 1}" for i in range(n))
        dirs = B_arr.T
        along = np.einsum("ij,ij->i", A_arr.T, dirs)
        bad = np.flatnonzero(np.abs(along) > 1e-9 * max(1.0, float(np.abs(A_arr).max())))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                f"thruster {names[i]!r} (#{i + 1}): torque column has a component "
                f"{along[i]:g} along its direction; no position produces it"
            )
        positions = np.cross(dirs, A_arr.T)
        return cls(names=names, positions=positions, directions=dirs, f_max=f_max, f_min=f_min)

    # ------------------------------------------------------------------ derived
    @property
    def n(self) -> int:
        """Number of thrusters."""
        return len(self.names)

    @cached_property
    def A(self) -> FloatArray:
        """Torque matrix, shape (3, n): column i is ``(d_i - com) x e_i``."""
        return locked(np.cross(self.positions - self.com, self.directions).T + 0.0)  # no -0.0

    @cached_property
    def B(self) -> FloatArray:
        """Force matrix, shape (3, n): column i is ``e_i``."""
        return locked(self.directions.T + 0.0)

    @cached_property
    def D(self) -> FloatArray:
        """Allocation matrix ``[A; B]``, shape (6, n): wrench = ``D @ thrusts``."""
        return locked(np.vstack([self.A, self.B]))

    # ------------------------------------------------------------------ operations
    def index(self, thrusters: Iterable[str | int] | str | int) -> NDArray[np.intp]:
        """Indices (0-based, config order) of thrusters given by name or index.

        Raises
        ------
        ConfigError
            For an unknown name, an index out of range, or a repeated thruster.
        """
        if isinstance(thrusters, (str, int, np.integer)):
            thrusters = [thrusters]
        out: list[int] = []
        lookup = {name: i for i, name in enumerate(self.names)}
        for t in thrusters:
            if isinstance(t, (int, np.integer)) and not isinstance(t, bool):
                if not 0 <= int(t) < self.n:
                    raise ConfigError(f"thruster index {t}: out of range 0..{self.n - 1}")
                i = int(t)
            elif isinstance(t, str) and t in lookup:
                i = lookup[t]
            else:
                listed = ", ".join(self.names[:12]) + (
                    f", ... ({self.n} in all)" if self.n > 12 else ""
                )
                raise ConfigError(f"thruster {short(t)}: unknown; valid names are {listed}")
            if i in out:
                raise ConfigError(f"thruster {self.names[i]!r}: given twice")
            out.append(i)
        return np.array(out, dtype=np.intp)

    def subset(self, thrusters: Iterable[str | int]) -> ThrusterConfig:
        """A new layout with only the given thrusters, in the order given."""
        idx = self.index(thrusters)
        if idx.size == 0:
            raise ConfigError("subset: no thrusters given")
        return ThrusterConfig(
            names=tuple(self.names[i] for i in idx),
            positions=self.positions[idx],
            directions=self.directions[idx],
            f_max=self.f_max[idx],
            f_min=self.f_min[idx],
            com=self.com,
        )

    def without(self, failed: Iterable[str | int] | str | int) -> ThrusterConfig:
        """A new layout with the given (failed) thrusters removed."""
        drop = set(self.index(failed).tolist())
        return self.subset([i for i in range(self.n) if i not in drop])

    def with_com(self, com: ArrayLike) -> ThrusterConfig:
        """The same thrusters about a moved centre of mass."""
        return ThrusterConfig(
            names=self.names,
            positions=self.positions,
            directions=self.directions,
            f_max=self.f_max,
            f_min=self.f_min,
            com=com,
        )

    def check_wrench(self, wrench: ArrayLike) -> FloatArray:
        """Return ``wrench`` as a private float vector of shape (6,), or raise.

        Accepted: a sequence or real (integer or floating) array of six finite
        numbers. The result is read-only (it can never be made writeable).
        Anything else (strings, bytes, booleans, complex or object values,
        ragged lists, masked entries, values beyond the float range, NaN or inf)
        raises; nothing is dropped or reinterpreted.

        Raises
        ------
        DemandError
            (a ``ValueError``) saying what was expected and what was found.
        """
        return as_wrench(wrench)

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            ThrusterConfig,
            (self.names, self.positions, self.directions, self.f_max, self.f_min, self.com),
        )

    def __repr__(self) -> str:
        return (
            f"ThrusterConfig(n={self.n}, names={list(self.names)!r}, "
            f"f_max=[{self.f_max.min():g}..{self.f_max.max():g}] N, com={self.com.tolist()})"
        )

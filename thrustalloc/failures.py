r"""Thruster failures: failed off (removed) and failed on (stuck at a fixed thrust).

A thruster *failed off* gives no thrust: it is removed from the layout
(:meth:`ThrusterConfig.without`) and reported at 0 N. A thruster *failed on* keeps
firing at a fixed thrust ``F_s``: its wrench ``D_s F_s`` is added to whatever the
other thrusters do, so the working thrusters are asked for

.. math:: C_w = C - \sum_{s \in \text{stuck}} D_s F_s

and the answer for the whole spacecraft is the working thrusts with the stuck and
failed-off ones put back in place. This module holds the model of such a layout
(:class:`FailedLayout`, built by :func:`apply_failures`);
:class:`~thrustalloc.allocators.failed.FailedAllocator` runs any registered allocator
with it, so that its :class:`~thrustalloc.allocation.Allocation` refers to the full
layout: thrusts of all ``n`` thrusters, ``achieved = D F`` of all of them and
``requested`` the original demand. Stuck thrusters fire, so they belong to the active
set and to its CDOP.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.numeric import number, real_array

__all__ = ["FailedLayout", "apply_failures", "failure_limits"]

FloatArray = NDArray[np.float64]


def _readonly(a: ArrayLike, dtype: Any = float) -> NDArray[Any]:
    return locked(a, np.dtype(dtype))


@dataclass(frozen=True, eq=False)
class FailedLayout:
    """A layout with some thrusters failed off and some stuck on.

    Build it with :func:`apply_failures`.

    Attributes
    ----------
    full : ThrusterConfig
        The installed layout, all ``n`` thrusters.
    working : ThrusterConfig
        The thrusters still under control (neither failed nor stuck), in config order.
    working_index : ndarray of int
        Their indices in ``full`` (0-based).
    failed_index : ndarray of int
        Indices of the thrusters failed off (0 N).
    stuck_index : ndarray of int
        Indices of the thrusters stuck on.
    stuck_thrust : ndarray
        Thrust of each stuck thruster, N, in the order of ``stuck_index``.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> layout = ta.apply_failures(config, failed=["T1"], stuck={"T2": 0.02})
    >>> layout.working.n, layout.failed_names, layout.stuck
    (14, ('T1',), {'T2': 0.02})
    """

    full: ThrusterConfig
    working: ThrusterConfig
    working_index: NDArray[np.intp]
    failed_index: NDArray[np.intp]
    stuck_index: NDArray[np.intp]
    stuck_thrust: FloatArray

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            _rebuild_layout,
            (
                self.full,
                self.working,
                self.working_index,
                self.failed_index,
                self.stuck_index,
                self.stuck_thrust,
            ),
        )

    @property
    def offset(self) -> FloatArray:
        """Wrench of the stuck thrusters, ``D_stuck @ F_stuck``, shape (6,)."""
        out = self.full.D[:, self.stuck_index] @ self.stuck_thrust
        return _readonly(out + 0.0)

    @property
    def failed_names(self) -> tuple[str, ...]:
        """Names of the thrusters failed off."""
        return tuple(self.full.names[i] for i in self.failed_index)

    @property
    def stuck(self) -> dict[str, float]:
        """Stuck thrusters by name: thrust, N."""
        pairs = zip(self.stuck_index, self.stuck_thrust, strict=True)
        return {self.full.names[i]: float(f) for i, f in pairs}

    @property
    def any(self) -> bool:
        """True when at least one thruster is failed or stuck."""
        return bool(self.failed_index.size or self.stuck_index.size)

    def expand(self, working_thrusts: ArrayLike) -> FloatArray:
        """Thrusts of all ``n`` thrusters from those of the working ones.

        Stuck thrusters get their stuck thrust, failed-off ones 0 N.

        Raises
        ------
        OptionError
            When ``working_thrusts`` does not have one value per working thruster.
        """
        w = real_array(working_thrusts, "working thrusts", OptionError)
        if w.shape != (self.working.n,):
            raise OptionError(
                f"working thrusts: expected shape ({self.working.n},), found {w.shape}"
            )
        full = np.zeros(self.full.n)
        full[self.working_index] = w
        full[self.stuck_index] = self.stuck_thrust
        return full

    @property
    def limits(self) -> tuple[dict[str, float], dict[str, float]]:
        """``(f_min, f_max)`` by name for ``Allocator.set_limits``.

        Failed-off thrusters get ``0, 0``, stuck ones ``F_s, F_s``; thrusters not
        named keep whatever limits they have.
        """
        values = dict.fromkeys(self.failed_names, 0.0)
        values.update(self.stuck)
        return dict(values), dict(values)

    def describe(self) -> str:
        """One line: which thrusters are failed off and which are stuck at what."""
        parts = []
        if self.failed_index.size:
            parts.append("failed off: " + ", ".join(self.failed_names))
        if self.stuck_index.size:
            parts.append(
                "stuck on: " + ", ".join(f"{k} at {v:g} N" for k, v in self.stuck.items())
            )
        return "; ".join(parts) if parts else "no failures"


def _rebuild_layout(
    full: ThrusterConfig,
    working: ThrusterConfig,
    working_index: ArrayLike,
    failed_index: ArrayLike,
    stuck_index: ArrayLike,
    stuck_thrust: ArrayLike,
) -> FailedLayout:
    """Unpickle a :class:`FailedLayout` with its arrays read-only again."""
    return FailedLayout(
        full=full,
        working=working,
        working_index=_readonly(working_index, np.intp),
        failed_index=_readonly(failed_index, np.intp),
        stuck_index=_readonly(stuck_index, np.intp),
        stuck_thrust=_readonly(stuck_thrust),
    )


def _parse_stuck(
    config: ThrusterConfig, stuck: Mapping[str | int, float] | None
) -> tuple[NDArray[np.intp], FloatArray]:
    if not stuck:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    idx = config.index(list(stuck))
    thrusts = []
    for i, value in zip(idx, stuck.values(), strict=True):
        name = config.names[i]
        f = number(
            value, f"stuck thruster {name!r}: thrust", OptionError, allow_inf=True, allow_nan=True
        )
        f_max = float(config.f_max[i])
        if not (np.isfinite(f) and 0.0 <= f <= f_max):
            raise OptionError(
                f"stuck thruster {name!r}: thrust {f:g} N is outside its range "
                f"[0, f_max = {f_max:g}] N"
            )
        thrusts.append(f)
    return idx, np.array(thrusts)


def apply_failures(
    config: ThrusterConfig,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | None = None,
) -> FailedLayout:
    """Describe thrusters failed off and stuck on.

    Parameters
    ----------
    config : ThrusterConfig
        The installed layout.
    failed : iterable of str or int
        Thrusters failed off (names or 0-based indices): they give 0 N.
    stuck : mapping of str or int to float, optional
        Thrusters failed on, with the thrust (N) each is stuck at, within ``[0, f_max]``.

    Returns
    -------
    FailedLayout

    Raises
    ------
    ConfigError
        For an unknown thruster (the message lists the valid names), a thruster given
        twice, a thruster both failed and stuck, or no working thruster left.
    OptionError
        For a stuck thrust outside ``[0, f_max]`` of its thruster (named with its limit).

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> layout = ta.apply_failures(config, failed=["T3"])
    >>> layout.working.names[:3]
    ('T1', 'T2', 'T4')
    """
    if isinstance(failed, (str, int, np.integer)):
        failed = [failed]
    failed_idx = config.index(list(failed))
    stuck_idx, stuck_thrust = _parse_stuck(config, stuck)
    both = sorted(set(failed_idx.tolist()) & set(stuck_idx.tolist()))
    if both:
        names = ", ".join(repr(config.names[i]) for i in both)
        raise ConfigError(f"thruster {names}: given as both failed off and stuck on; choose one")
    out = set(failed_idx.tolist()) | set(stuck_idx.tolist())
    working_idx = np.array([i for i in range(config.n) if i not in out], dtype=np.intp)
    if working_idx.size == 0:
        raise ConfigError(
            f"failures: all {config.n} thrusters are failed or stuck; none is left to allocate"
        )
    working = config.subset(working_idx.tolist()) if out else config
    order = np.argsort(stuck_idx)
    return FailedLayout(
        full=config,
        working=working,
        working_index=_readonly(working_idx, np.intp),
        failed_index=_readonly(np.sort(failed_idx), np.intp),
        stuck_index=_readonly(stuck_idx[order], np.intp),
        stuck_thrust=_readonly(stuck_thrust[order]),
    )


def failure_limits(
    config: ThrusterConfig,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | None = None,
) -> tuple[dict[str, float], dict[str, float]]:
    """Limits that fail thrusters off or stuck on, for ``Allocator.set_limits``.

    ``alloc.set_limits(*failure_limits(config, ["T3"], {"T7": 0.01}))`` switches a
    failure in, mid-run, in one call; the arguments are checked as in
    :func:`apply_failures`.

    Returns
    -------
    f_min, f_max : dict of str to float
        By thruster name: 0 N for each failed-off one, the stuck thrust for each stuck one.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> ta.failure_limits(config, failed=["T1"], stuck={"T2": 0.02})
    ({'T1': 0.0, 'T2': 0.02}, {'T1': 0.0, 'T2': 0.02})
    """
    return apply_failures(config, failed, stuck).limits

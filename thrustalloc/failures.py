r"""Thruster failures: failed off (removed) and failed on (stuck at a fixed thrust).

A thruster *failed off* gives no thrust: it is removed from the layout
(:meth:`ThrusterConfig.without`) and reported at 0 N. A thruster *failed on* keeps
firing at a fixed thrust ``F_s``: its wrench ``D_s F_s`` is added to whatever the
other thrusters do, so the working thrusters are asked for

.. math:: C_w = C - \sum_{s \in \text{stuck}} D_s F_s

and the answer for the whole spacecraft is the working thrusts with the stuck and
failed-off ones put back in place. :class:`FailedAllocator` does this around any
registered allocator, so that its :class:`~thrustalloc.allocation.Allocation` refers to
the full layout: thrusts of all ``n`` thrusters, ``achieved = D F`` of all of them and
``requested`` the original demand. Stuck thrusters fire, so they belong to the active
set and to its CDOP.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation, Status
from thrustalloc.allocators.base import Allocator, get_allocator_class
from thrustalloc.allocators.limits import parse_limits
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError

__all__ = [
    "FailedAllocator",
    "FailedLayout",
    "apply_failures",
    "failed_allocator",
    "failure_limits",
]

FloatArray = NDArray[np.float64]


def _readonly(a: ArrayLike, dtype: Any = float) -> NDArray[Any]:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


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
    """

    full: ThrusterConfig
    working: ThrusterConfig
    working_index: NDArray[np.intp]
    failed_index: NDArray[np.intp]
    stuck_index: NDArray[np.intp]
    stuck_thrust: FloatArray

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
        return {self.full.names[i]: float(f) for i, f in zip(self.stuck_index, self.stuck_thrust)}

    @property
    def any(self) -> bool:
        """True when at least one thruster is failed or stuck."""
        return bool(self.failed_index.size or self.stuck_index.size)

    def working_demand(self, wrench: ArrayLike) -> FloatArray:
        """The wrench the working thrusters must make: ``wrench - offset``."""
        return self.full.check_wrench(wrench) - self.offset

    def expand(self, working_thrusts: ArrayLike) -> FloatArray:
        """Thrusts of all ``n`` thrusters from those of the working ones.

        Stuck thrusters get their stuck thrust, failed-off ones 0 N.

        Raises
        ------
        OptionError
            When ``working_thrusts`` does not have one value per working thruster.
        """
        w = np.asarray(working_thrusts, dtype=float)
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
        """``(f_min, f_max)`` by name for :meth:`Allocator.set_limits`.

        Failed-off thrusters get ``0, 0``, stuck ones ``F_s, F_s``; thrusters not
        named keep whatever limits they have.
        """
        values = {name: 0.0 for name in self.failed_names}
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


def _parse_stuck(
    config: ThrusterConfig, stuck: Mapping[str | int, float] | None
) -> tuple[NDArray[np.intp], FloatArray]:
    if not stuck:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    idx = config.index(list(stuck))
    thrusts = []
    for i, value in zip(idx, stuck.values()):
        name = config.names[i]
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise OptionError(
                f"stuck thruster {name!r}: thrust must be a number, found {value!r}"
            ) from None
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
    """Limits that fail thrusters off or stuck on, for :meth:`Allocator.set_limits`.

    ``alloc.set_limits(*failure_limits(config, ["T3"], {"T7": 0.01}))`` switches a
    failure in, mid-run, in one call; the arguments are checked as in
    :func:`apply_failures`.

    Returns
    -------
    f_min, f_max : dict of str to float
        By thruster name: 0 N for each failed-off one, the stuck thrust for each stuck one.
    """
    return apply_failures(config, failed, stuck).limits


#: Options that hold one value per thruster (sliced to the working thrusters for ``inner``).
_PER_THRUSTER = ("weights", "thrust_weights", "preferred", "max_rate")


class FailedAllocator(Allocator):
    """Any allocator with thrusters failed off or stuck on, answering for the full layout.

    Built by :func:`failed_allocator`: the allocator is built once for the full layout
    and the failures are its limits (:meth:`Allocator.set_limits`: ``0, 0`` for a
    thruster failed off, ``F_s, F_s`` for one stuck at ``F_s``), so
    :meth:`set_failures` switches another failure in, mid-run, in one call.

    Built directly as ``FailedAllocator(layout, inner)`` with ``inner`` an allocator
    for ``layout.working``: each :meth:`allocate` subtracts the stuck thrusters'
    wrench from the demand, allocates it with ``inner`` and expands the answer back to
    the full layout.

    Either way the status, message, backend and iterations are the allocator's own, the
    thrusts are those of all ``n`` thrusters (failed ones at 0 N, stuck ones at their
    thrust) and the residual equals that of the working thrusters on the reduced demand.

    Parameters
    ----------
    layout : FailedLayout
        From :func:`apply_failures`.
    inner : Allocator
        An allocator built for ``layout.working``.
    """

    def __init__(self, layout: FailedLayout, inner: Allocator) -> None:
        if inner.config is not layout.working:
            raise OptionError(
                f"{inner.name}: the inner allocator must be built for layout.working "
                f"({layout.working.n} thrusters), found one for {inner.config.n}"
            )
        super().__init__(layout.full)
        self.layout = layout
        self._inner: Allocator | None = inner
        self._full: Allocator | None = None
        self.name = inner.name  # type: ignore[misc]
        self._offset = layout.offset

    @classmethod
    def from_full(cls, layout: FailedLayout, alloc: Allocator) -> FailedAllocator:
        """Wrap an allocator built for ``layout.full``; the failures become its limits.

        Raises
        ------
        OptionError
            ``alloc`` is not built for ``layout.full``.
        """
        if alloc.config is not layout.full:
            raise OptionError(
                f"{alloc.name}: the allocator must be built for layout.full "
                f"({layout.full.n} thrusters), found one for {alloc.config.n}"
            )
        self = cls.__new__(cls)
        Allocator.__init__(self, layout.full)
        self.name = alloc.name  # type: ignore[misc]
        self._full = alloc
        self._inner = None
        self.layout = apply_failures(layout.full)
        self._offset = self.layout.offset
        self.set_failures(
            layout.failed_index.tolist(),
            dict(zip(layout.stuck_index.tolist(), layout.stuck_thrust.tolist())),
        )
        return self

    @property
    def inner(self) -> Allocator:
        """An allocator of the same kind for ``layout.working``.

        Built for :func:`failed_allocator` on first access, with the same options
        (per-thruster ones cut to the working thrusters).
        """
        if self._inner is None or self._inner.config is not self.layout.working:
            assert self._full is not None
            opts = dict(self._full.options)
            keep = self.layout.working_index
            for k in _PER_THRUSTER:
                v = opts.get(k)
                if isinstance(v, tuple) and len(v) == self.layout.full.n:
                    opts[k] = tuple(v[i] for i in keep)
            self._inner = get_allocator_class(self.name)(self.layout.working, **opts)
        return self._inner

    @property
    def options(self) -> Mapping[str, Any]:
        """The allocator's options."""
        return (self._full or self.inner).options

    @property
    def backend(self) -> str:
        """The allocator's backend."""
        return (self._full or self.inner).backend

    def set_failures(
        self, failed: Iterable[str | int] = (), stuck: Mapping[str | int, float] | None = None
    ) -> None:
        """Replace the failures, for every following call (layouts from :func:`failed_allocator`).

        Thrusters no longer failed or stuck get the layout's limits back; the others
        keep theirs. Checked as :func:`apply_failures` checks its arguments.

        Raises
        ------
        OptionError
            The allocator was built as ``FailedAllocator(layout, inner)`` (its inner
            allocator is fixed to one set of working thrusters).
        """
        full = self._full
        if full is None:
            raise OptionError(
                f"{self.name}: built for one set of working thrusters; build it with "
                "failed_allocator(...) to switch failures"
            )
        layout = apply_failures(self.config, failed, stuck)
        with self._lock, full._lock:
            old = self.layout
            back = np.setdiff1d(
                np.concatenate([old.failed_index, old.stuck_index]),
                np.concatenate([layout.failed_index, layout.stuck_index]),
            )
            f_min, f_max = layout.limits
            for i in back.tolist():
                name = self.config.names[i]
                f_min[name] = float(self.config.f_min[i])
                f_max[name] = float(self.config.f_max[i])
            full.set_limits(f_min, f_max)
            self.layout = layout
            self._offset = layout.offset

    def set_limits(self, f_min: Any = None, f_max: Any = None) -> None:
        """Change the limits of the full layout; failed and stuck thrusters stay so.

        Raises
        ------
        OptionError
            As :meth:`Allocator.set_limits`, and for a change to a failed or stuck
            thruster's limits (use :meth:`set_failures`).
        """
        with self._lock:
            lo, hi = parse_limits(self.config, f_min, f_max, *self.limits)
            out = np.concatenate([self.layout.failed_index, self.layout.stuck_index])
            cur_lo, cur_hi = self.limits
            for i in out.tolist():
                if lo[i] != cur_lo[i] or hi[i] != cur_hi[i]:
                    raise OptionError(
                        f"set_limits: {self.config.names[i]} is failed or stuck here; "
                        "change it with set_failures"
                    )
            if self._full is not None:
                self._full.set_limits(lo, hi)
            else:
                self.inner.set_limits(lo[self.layout.working_index], hi[self.layout.working_index])

    def reset_limits(self) -> None:
        """The layout's limits for every thruster that is not failed or stuck."""
        with self._lock:
            lo = np.array(self.config.f_min)
            hi = np.array(self.config.f_max)
            out = np.concatenate([self.layout.failed_index, self.layout.stuck_index])
            cur_lo, cur_hi = self.limits
            lo[out], hi[out] = cur_lo[out], cur_hi[out]
            self.set_limits(lo, hi)

    @property
    def limits(self) -> tuple[FloatArray, FloatArray]:
        """The limits in force for all ``n`` thrusters (failed ones ``0, 0``)."""
        if self._full is not None:
            return self._full.limits
        lo, hi = self.inner.limits
        full_lo = np.zeros(self.config.n)
        full_hi = np.zeros(self.config.n)
        full_lo[self.layout.working_index], full_hi[self.layout.working_index] = lo, hi
        full_lo[self.layout.stuck_index] = self.layout.stuck_thrust
        full_hi[self.layout.stuck_index] = self.layout.stuck_thrust
        for a in (full_lo, full_hi):
            a.flags.writeable = False
        return full_lo, full_hi

    def allocate(self, wrench: ArrayLike) -> Allocation:
        """Allocate one wrench for the full layout (see :meth:`Allocator.allocate`)."""
        if self._full is not None:
            return self._full.allocate(wrench)
        return super().allocate(wrench)

    def _allocate(self, wrench: FloatArray) -> tuple[FloatArray, Status, int, str]:
        result = self.inner.allocate(wrench - self._offset)
        thrusts = self.layout.expand(result.thrusts)
        return thrusts, result.status, result.iterations, result.message

    def __repr__(self) -> str:
        return f"FailedAllocator({self._full or self.inner!r}, {self.layout.describe()})"


def failed_allocator(
    name: str,
    config: ThrusterConfig,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | None = None,
    **options: Any,
) -> FailedAllocator:
    """Build the allocator ``name`` for ``config`` with thrusters failed or stuck.

    The allocator is built once for the full layout; the failures are its limits
    (:meth:`Allocator.set_limits`), so :meth:`FailedAllocator.set_failures` changes
    them mid-run without a rebuild.

    Parameters
    ----------
    name : str
        A registered allocator name.
    config : ThrusterConfig
        The installed layout.
    failed, stuck
        As in :func:`apply_failures`.
    **options
        The allocator's options (per-thruster ones for all ``n`` thrusters).

    Returns
    -------
    FailedAllocator
        Its allocations refer to the full layout.
    """
    layout = apply_failures(config, failed, stuck)
    return FailedAllocator.from_full(layout, get_allocator_class(name)(config, **options))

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

from thrustalloc.allocation import Allocation
from thrustalloc.allocators.base import Allocator, Answer, get_allocator_class
from thrustalloc.allocators.limits import parse_limits
from thrustalloc.config import ThrusterConfig, locked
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


#: Options that hold one value per thruster (cut to the working thrusters for ``inner``).
_PER_THRUSTER = ("weights", "thrust_weights", "preferred", "max_rate")


class FailedAllocator(Allocator):
    """Any allocator with thrusters failed off or stuck on, answering for the full layout.

    Built by :func:`failed_allocator` (or :meth:`from_full`): the allocator is built
    once for the full layout and the failures are its limits
    (:meth:`Allocator.set_limits`: ``0, 0`` for a thruster failed off, ``F_s, F_s`` for
    one stuck at ``F_s``), so :meth:`set_failures` switches another failure in, mid-run,
    in one call.

    Built as ``FailedAllocator(layout, inner)`` with ``inner`` an allocator for
    ``layout.working``: each :meth:`allocate` subtracts the stuck thrusters' wrench
    from the demand, allocates it with ``inner`` and expands the answer back to the
    full layout.

    Either way the status, message, backend and iterations are the allocator's own,
    the thrusts are those of all ``n`` thrusters (failed ones at 0 N, stuck ones at
    their thrust) and the residual equals that of the working thrusters on the reduced
    demand.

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
        self._layout = layout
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
        self._layout = apply_failures(layout.full)
        self._offset = self._layout.offset
        object.__setattr__(self, "_sealed", True)
        self.set_failures(
            layout.failed_index.tolist(),
            dict(zip(layout.stuck_index.tolist(), layout.stuck_thrust.tolist())),
        )
        return self

    @property
    def layout(self) -> FailedLayout:
        """The failures in force."""
        return self._layout

    @property
    def inner(self) -> Allocator:
        """An allocator of the same kind for ``layout.working``.

        For :func:`failed_allocator` it is built on first access (and again after
        :meth:`set_failures`), with the same options, per-thruster ones cut to the
        working thrusters; allocations do not go through it.
        """
        inner = self._inner
        if inner is None or inner.config is not self._layout.working:
            assert self._full is not None
            opts = dict(self._full.options)
            keep = self._layout.working_index
            for k in _PER_THRUSTER:
                v = opts.get(k)
                if isinstance(v, tuple) and len(v) == self._layout.full.n:
                    opts[k] = tuple(v[i] for i in keep)
            inner = self._inner = get_allocator_class(self.name)(self._layout.working, **opts)
        return inner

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
        """Replace the failures for every following call (:func:`failed_allocator` only).

        Thrusters no longer failed or stuck get the layout's limits back; the others
        keep theirs. The arguments are checked as :func:`apply_failures` checks them.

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
        layout = apply_failures(self._config, failed, stuck)
        with self._lock:
            old = self._layout
            back = np.setdiff1d(
                np.concatenate([old.failed_index, old.stuck_index]),
                np.concatenate([layout.failed_index, layout.stuck_index]),
            )
            f_min, f_max = layout.limits
            for i in back.tolist():
                name = self._config.names[i]
                f_min[name] = float(self._config.f_min[i])
                f_max[name] = float(self._config.f_max[i])
            full.set_limits(f_min, f_max)
            self._layout = layout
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
            cur_lo, cur_hi = self.limits
            lo, hi = parse_limits(self._config, f_min, f_max, cur_lo, cur_hi)
            out = np.concatenate([self._layout.failed_index, self._layout.stuck_index])
            for i in out.tolist():
                if lo[i] != cur_lo[i] or hi[i] != cur_hi[i]:
                    raise OptionError(
                        f"set_limits: {self._config.names[i]} is failed or stuck here; "
                        "change it with set_failures"
                    )
            if self._full is not None:
                self._full.set_limits(lo, hi)
            else:
                keep = self._layout.working_index
                self.inner.set_limits(lo[keep], hi[keep])

    def reset_limits(self) -> None:
        """The layout's limits for every thruster that is not failed or stuck."""
        lo = np.array(self._config.f_min)
        hi = np.array(self._config.f_max)
        out = np.concatenate([self._layout.failed_index, self._layout.stuck_index])
        cur_lo, cur_hi = self.limits
        lo[out], hi[out] = cur_lo[out], cur_hi[out]
        self.set_limits(lo, hi)

    @property
    def limits(self) -> tuple[FloatArray, FloatArray]:
        """The limits set for all ``n`` thrusters (failed ones ``0, 0``)."""
        if self._full is not None:
            return self._full.limits
        return self._expand_limits(*self.inner.limits)

    @property
    def f_min(self) -> FloatArray:
        """Minimum thrust of each of the ``n`` thrusters now in force, N."""
        if self._full is not None:
            return self._full.f_min
        return self._expand_limits(self.inner.f_min, self.inner.f_max)[0]

    @property
    def f_max(self) -> FloatArray:
        """Maximum thrust of each of the ``n`` thrusters now in force, N."""
        if self._full is not None:
            return self._full.f_max
        return self._expand_limits(self.inner.f_min, self.inner.f_max)[1]

    def _expand_limits(self, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
        lay = self._layout
        full_lo = np.zeros(self._config.n)
        full_hi = np.zeros(self._config.n)
        full_lo[lay.working_index], full_hi[lay.working_index] = lo, hi
        full_lo[lay.stuck_index] = lay.stuck_thrust
        full_hi[lay.stuck_index] = lay.stuck_thrust
        return locked(full_lo), locked(full_hi)

    def set_previous(self, thrusts: ArrayLike | None) -> None:
        """As :meth:`Allocator.set_previous`, for all ``n`` thrusters."""
        if self._full is not None:
            self._full.set_previous(thrusts)
        else:
            keep = self._layout.working_index
            self.inner.set_previous(None if thrusts is None else np.asarray(thrusts)[keep])

    def allocate(self, wrench: ArrayLike) -> Allocation:
        """Allocate one wrench for the full layout (see :meth:`Allocator.allocate`)."""
        if self._full is not None:
            return self._full.allocate(wrench)
        return super().allocate(wrench)

    def _allocate(self, wrench: FloatArray) -> Answer:
        result = self.inner.allocate(wrench - self._offset)
        thrusts = self._layout.expand(result.thrusts)
        return (
            thrusts,
            result.status,
            result.iterations,
            result.message,
            result.backend,
            result.fallback_reason,
        )

    def __reduce__(self) -> tuple[Any, ...]:
        if self._full is not None:
            return (FailedAllocator.from_full, (self._layout, self._full))
        return (FailedAllocator, (self._layout, self.inner))

    def __repr__(self) -> str:
        return f"FailedAllocator({self._full or self.inner!r}, {self._layout.describe()})"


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

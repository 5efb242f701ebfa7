"""Any allocator with thrusters failed off or stuck on: :class:`FailedAllocator`.

The failures are described by a :class:`~thrustalloc.failures.FailedLayout`
(:func:`~thrustalloc.failures.apply_failures`); :func:`failed_allocator` builds the
allocator once for the full layout and makes the failures its limits, so they can
change mid-run without a rebuild.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Allocation
from thrustalloc.allocators.base import Allocator, Answer, get_allocator_class
from thrustalloc.allocators.batch import AllocationBatch
from thrustalloc.allocators.limits import Limits, parse_limits
from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.errors import OptionError
from thrustalloc.failures import FailedLayout, apply_failures

__all__ = ["FailedAllocator", "failed_allocator"]

FloatArray = NDArray[np.float64]


#: Options that hold one value per thruster (cut to the working thrusters for ``inner``).
_PER_THRUSTER = ("weights", "preferred", "max_rate")


class FailedAllocator(Allocator):
    """Any allocator with thrusters failed off or stuck on, answering for the full layout.

    Built by :func:`failed_allocator` (or :meth:`from_full`): the allocator is built
    once for the full layout and the failures are its limits
    (``Allocator.set_limits``: ``0, 0`` for a thruster failed off, ``F_s, F_s`` for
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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> fa = ta.failed_allocator("lp", config, failed=["T1"], stuck={"T2": 0.02})
    >>> result = fa.allocate([0, 0, 0, 0.01, 0, 0])
    >>> result.status.value, result.thrusts[:2].tolist()  # T1 off, T2 stuck at 0.02 N
    ('optimal', [0.0, 0.02])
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
        self = cls._around(apply_failures(layout.full), alloc)
        self.set_failures(
            layout.failed_index.tolist(),
            dict(zip(layout.stuck_index.tolist(), layout.stuck_thrust.tolist(), strict=True)),
        )
        return self

    @classmethod
    def _around(cls, layout: FailedLayout, alloc: Allocator) -> FailedAllocator:
        """Wrap ``alloc`` (for ``layout.full``) whose limits already hold ``layout``'s failures."""
        self = cls.__new__(cls)
        Allocator.__init__(self, layout.full)
        self.name = alloc.name  # type: ignore[misc]
        self._full = alloc
        self._inner = None
        self._layout = layout
        self._offset = layout.offset
        object.__setattr__(self, "_sealed", True)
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
            As ``Allocator.set_limits``, and for a change to a failed or stuck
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
        with self._lock:  # the failures and the limits read as one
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
    def in_force(self) -> Limits:
        """The limits in force for all ``n`` thrusters, ``(f_min, f_max)``, in one read."""
        if self._full is not None:
            return self._full.in_force
        return self._expand_limits(*self.inner.in_force)

    @property
    def f_min(self) -> FloatArray:
        """Minimum thrust of each of the ``n`` thrusters now in force, N."""
        return self.in_force.f_min

    @property
    def f_max(self) -> FloatArray:
        """Maximum thrust of each of the ``n`` thrusters now in force, N."""
        return self.in_force.f_max

    def _expand_limits(self, lo: FloatArray, hi: FloatArray) -> Limits:
        lay = self._layout
        full_lo = np.zeros(self._config.n)
        full_hi = np.zeros(self._config.n)
        full_lo[lay.working_index], full_hi[lay.working_index] = lo, hi
        full_lo[lay.stuck_index] = lay.stuck_thrust
        full_hi[lay.stuck_index] = lay.stuck_thrust
        return Limits(locked(full_lo), locked(full_hi))

    def set_previous(self, thrusts: ArrayLike | None) -> None:
        """As ``Allocator.set_previous``, for all ``n`` thrusters."""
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

    def allocate_batch(self, wrenches: ArrayLike) -> AllocationBatch:
        """Allocate each row of a (k, 6) array for the full layout, as ``allocate_batch``.

        A :func:`failed_allocator` answers with its allocator's own batch path, under
        the limits in force (failures included).
        """
        if self._full is not None:
            return self._full.allocate_batch(wrenches)
        return super().allocate_batch(wrenches)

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
        with self._lock:  # the failures and the wrapped allocator's state as one
            if self._full is not None:
                return (_rebuild_around, (self._layout, self._full.__reduce__()))
            return (FailedAllocator, (self._layout, self.inner))

    def __repr__(self) -> str:
        return f"FailedAllocator({self._full or self.inner!r}, {self._layout.describe()})"


def _rebuild_around(layout: FailedLayout, full: tuple[Any, ...]) -> FailedAllocator:
    """Unpickle a :func:`failed_allocator`: the allocator with its state, then the wrapper."""
    rebuild, args = full[:2]
    return FailedAllocator._around(layout, rebuild(*args))


def failed_allocator(
    name: str,
    config: ThrusterConfig,
    failed: Iterable[str | int] = (),
    stuck: Mapping[str | int, float] | None = None,
    **options: Any,
) -> FailedAllocator:
    """Build the allocator ``name`` for ``config`` with thrusters failed or stuck.

    The allocator is built once for the full layout; the failures are its limits
    (``Allocator.set_limits``), so :meth:`FailedAllocator.set_failures` changes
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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> fa = ta.failed_allocator("qp", config, failed=["T1", "T2"])
    >>> fa.allocate([0, 0, 0, 0.01, 0, 0]).thrusts[:2].tolist()
    [0.0, 0.0]
    """
    layout = apply_failures(config, failed, stuck)
    return FailedAllocator.from_full(layout, get_allocator_class(name)(config, **options))

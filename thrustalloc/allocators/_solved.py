"""Shared pieces of the allocators that hand a neutral problem to a solver backend."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocators.base import Allocator
from thrustalloc.allocators.limits import BoundedProblems
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import resolve_length
from thrustalloc.errors import OptionError
from thrustalloc.solvers import LP, QP, Prepared, get_backend

__all__ = ["SolvedAllocator", "as_weights", "wrench_weights"]


def wrench_weights(config: ThrusterConfig, length: float | None = None) -> NDArray[np.float64]:
    """Per-row weights ``[1/L, 1/L, 1/L, 1, 1, 1]`` that turn N·m into N.

    ``L`` is ``length`` (m) or, by default, the layout's RMS torque arm
    (:func:`~thrustalloc.diagnostics.characteristic_length`).
    """
    L = resolve_length(config, length)
    return np.array([1 / L] * 3 + [1.0] * 3)


class SolvedAllocator(Allocator):
    """An allocator that prepares its problems once on one backend.

    Subclasses set :attr:`default_backend` and build their problems in ``__init__``
    with :meth:`_prepare`.
    """

    #: Backend used when the ``backend`` option is ``None``.
    default_backend: ClassVar[str] = ""

    def __init__(
        self,
        config: ThrusterConfig,
        backend: str | None,
        solver_settings: Mapping[str, Any] | None,
    ) -> None:
        super().__init__(config)
        self._backend = get_backend(backend or self.default_backend)
        self.solver_settings = MappingProxyType(dict(solver_settings or {}))
        self._bounded = BoundedProblems(config.f_max)

    @property
    def backend(self) -> str:
        """Name of the backend in use."""
        return self._backend.name

    def _prepare(self, problem: LP | QP) -> Prepared:
        kind = "lp" if isinstance(problem, LP) else "qp"
        if kind not in self._backend.kinds:
            raise OptionError(
                f"{self.name}: backend {self._backend.name!r} does not solve {kind.upper()}s"
            )
        prepared = self._backend.prepare(problem, **self.solver_settings)
        self._bounded.add(prepared)
        return prepared

    def _limits_changed(self) -> None:
        self._bounded.push(*self.limits)

    def _window_changed(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> None:
        self._bounded.push(lo, hi)


def as_weights(values: ArrayLike | None, n: int, what: str) -> NDArray[np.float64]:
    """Validated positive weight vector of length ``n`` (ones when ``values`` is None)."""
    if values is None:
        return np.ones(n)
    w = np.asarray(values, dtype=float)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise OptionError(f"{what}: expected {n} positive finite numbers, found {values!r}")
    return w

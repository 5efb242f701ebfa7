"""Shared pieces of the allocators that hand a neutral problem to solver backends.

A :class:`SolvedAllocator` prepares its problems once on each backend of an ordered
*fallback chain* (its chosen backend first, then the rest of the allocator's
``default_chain``, skipping those not installed). Per call, the first backend's answer
goes through the allocator's ``Verdict``; a
backend that raises, returns no answer, NaN, a wrong length, thrusts outside the
limits or a wrench that misses a demand not shown out of reach is followed by the next
one, after its problems are reset (a backend that once saw a bad problem is not
poisoned for the next call). When every backend fails the command is ``f_min`` (all
thrusters at their minimum) with status ``failed`` and a message naming what each
backend did.

A demand with a component larger than :data:`~thrustalloc.allocators.base.HUGE_FACTOR`
times the largest attainable one is certainly out of reach; it is solved for its
direction scaled to that size, so no solver ever sees a huge number and the saturated
answer of a huge demand is that of its direction.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators.base import HUGE_FACTOR, Allocator, Answer
from thrustalloc.allocators.batch import BatchRows
from thrustalloc.allocators.reach import Found, family, reach_lps, reach_solve
from thrustalloc.allocators.rows import huge_scaled, solved_rows
from thrustalloc.allocators.verdict import Check, ReachResult
from thrustalloc.config import ThrusterConfig, locked
from thrustalloc.diagnostics import resolve_length
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.numeric import MAX_RATIO, real_array
from thrustalloc.solvers import LP, Prepared, available_backends, get_backend

__all__ = ["SolvedAllocator", "Stage", "as_weights", "wrench_weights"]

FloatArray = NDArray[np.float64]


def wrench_weights(config: ThrusterConfig, length: float | None = None) -> NDArray[np.float64]:
    """Per-row weights ``[1/L, 1/L, 1/L, 1, 1, 1]`` that turn N·m into N.

    ``L`` is ``length`` (m) or, by default, the layout's RMS torque arm
    (``characteristic_length``).
    """
    L = resolve_length(config, length)
    return np.array([1 / L] * 3 + [1.0] * 3)


@dataclass(eq=False)
class Stage:
    """One backend of the chain and the problems prepared on it.

    Attributes
    ----------
    backend : str
        The backend's name.
    problems : tuple of Prepared
        The allocator's problems on it (its main one first).
    reach : callable or None
        The reach check for its answers (on a backend of another family), or None.
    bounds : int
        Version of the limits its problems hold.
    fast : bool
        True when the main problem has a fast path of its own (``Prepared.solve_x``).
    """

    backend: str
    problems: tuple[Prepared, ...]
    reach: Any = None
    bounds: int = 0

    def __post_init__(self) -> None:
        self.fast = type(self.problems[0]).solve_x is not Prepared.solve_x

    def reset(self) -> None:
        for p in self.problems:
            p.reset()


class SolvedAllocator(Allocator):
    """An allocator that prepares its problems on a chain of backends.

    Subclasses set :attr:`default_backend` and :attr:`default_chain`, compute their
    problem data in ``__init__`` and then call :meth:`_build_chain`; they implement
    :meth:`_build` (the problems of one backend) and :meth:`_solve_stage`.
    """

    #: Backend used when the ``backend`` option is ``None``.
    default_backend: ClassVar[str] = ""
    #: Backends tried, in order, after the chosen one (absent ones are skipped).
    default_chain: ClassVar[tuple[str, ...]] = ()
    #: Backends for the independent feasibility check (one of another family is used).
    reach_backends: ClassVar[tuple[str, ...]] = ("highs", "clarabel", "daqp")

    claims_limits = True

    def __init__(
        self,
        config: ThrusterConfig,
        backend: str | None,
        solver_settings: Mapping[str, Any] | None,
        fallbacks: Sequence[str] | None,
        length: float | None,
    ) -> None:
        super().__init__(config)
        self.solver_settings = MappingProxyType(dict(solver_settings or {}))
        if isinstance(fallbacks, str):
            raise OptionError(f"{self.name}: fallbacks must be a sequence of backend names")
        self.fallbacks = None if fallbacks is None else tuple(fallbacks)
        self.length = length
        self._primary = get_backend(backend or self.default_backend)
        # Problems are solved in scaled units: u = F / f_scale (f_scale: the config's
        # f_max), wrench rows weighted by Wv and divided by f_ref = max f_max, so every
        # solver tolerance is relative to the thrust level.
        self._wv = wrench_weights(config, length)
        self._f_scale = np.array(config.f_max)
        self._f_ref = float(config.f_max.max())
        self._row_scale = self._wv / self._f_ref
        self._M = self._row_scale[:, None] * config.D * self._f_scale
        self._stages: list[Stage] = []
        self._reach_lps: list[tuple[str, Prepared]] = []
        self._memo = None
        self._found: tuple[str, FloatArray] | None = None
        self._bounds_version = 0  # bumped by every change of the limits in force
        self._reach_bounds = 0  # version of the limits the reach LPs hold

    @property
    def backend(self) -> str:
        """Name of the chosen (first) backend."""
        return self._primary.name

    @property
    def chain(self) -> tuple[str, ...]:
        """The backends tried in order for each call (the chosen one first)."""
        return tuple(s.backend for s in self._stages)

    # ------------------------------------------------------------------ set-up
    def _kind(self) -> str:
        raise NotImplementedError

    def _build(self, backend: str, settings: Mapping[str, Any]) -> tuple[Prepared, ...]:
        """Prepare this allocator's problems on ``backend``."""
        raise NotImplementedError

    def _limits_changed(self) -> None:
        # problems take the new bounds when next solved (_sync): a change costs nothing
        # until then, and only the stages that solve pay
        self._bounds_version = self.__dict__.get("_bounds_version", -1) + 1

    def _sync(self, problems: Sequence[Prepared]) -> None:
        """Hand the bounds in force to ``problems`` (thrusts are their first variables)."""
        lb, ub = self._bounds()
        for p in problems:
            p.set_bounds(lb, ub)

    def _synced(self, stage: Stage) -> Stage:
        if stage.bounds != self._bounds_version:
            self._sync(stage.problems)
            stage.bounds = self._bounds_version
        return stage

    def _bounds(self) -> tuple[FloatArray, FloatArray]:
        """Bounds of the scaled thrusts ``u = F / f_scale`` for the limits in force."""
        return self._f_min_now / self._f_scale, self._f_max_now / self._f_scale

    def _reach_problem(self) -> LP:
        """The feasibility LP of the reach check: least fuel with ``M u = b``, in bounds."""
        lb, ub = self._bounds()
        cost = self._f_scale / self._f_ref
        return LP(cost, A_eq=self._M, b_eq=np.zeros(6), lb=lb, ub=ub)

    def _build_chain(self) -> None:
        """Prepare the problems on every backend of the chain and the reach check."""
        kind = self._kind()
        primary = self._primary.name
        if kind not in self._primary.kinds:
            raise OptionError(f"{self.name}: backend {primary!r} does not solve {kind.upper()}s")
        chain = self.default_chain if self.fallbacks is None else self.fallbacks
        installed = set(available_backends(kind))
        names = [primary] + [b for b in dict.fromkeys(chain) if b != primary]
        for k, name in enumerate(names):
            if k and name not in installed:
                if self.fallbacks is not None:
                    raise OptionError(
                        f"{self.name}: fallback backend {name!r} is not installed or does not "
                        f"solve {kind.upper()}s; installed: {', '.join(sorted(installed))}"
                    )
                continue
            settings = self.solver_settings if k == 0 else {}
            self._stages.append(Stage(name, self._build(name, settings)))
        # the reach check (thrustalloc.allocators.reach): HiGHS first, then one backend
        # of another family
        self._reach_lps = reach_lps(self.reach_backends, self._reach_problem())
        for stage in self._stages:
            stage.reach = self._reach_check(stage.backend)

    # ------------------------------------------------------------------ hot path
    def _solve_stage(
        self, stage: Stage, wrench: FloatArray
    ) -> tuple[FloatArray | None, bool, int, str]:
        """Solve on one backend: ``(thrusts or None, claims_met, iterations, note)``.

        ``wrench`` is the demand, or a huge one scaled to its direction (then
        ``self._size > self._huge``).

        ``claims_met`` is True when the backend's answer is meant to meet the demand
        exactly (it is then rejected unless the verdict finds it met); ``note`` is the
        message of a saturated answer, or what went wrong.
        """
        raise NotImplementedError

    def _allocate(self, wrench: FloatArray) -> Answer:
        if self._size <= self._huge:  # the hot path: first backend, demand met
            stage = self._synced(self._stages[0])
            try:
                first = self._solve_stage(stage, wrench)
            except Exception:
                return self._through_chain(wrench, False)
            thrusts = first[0]
            if thrusts is not None and self._verdict.met(thrusts, wrench):
                return thrusts, Status.OPTIMAL, first[2], "", stage.backend, ""
            return self._through_chain(wrench, False, first)
        # a huge demand is solved for its direction at the size HUGE_FACTOR * reach
        return self._through_chain(huge_scaled(wrench, self._size, self._huge), True)

    def _through_chain(
        self,
        target: FloatArray,
        huge: bool,
        first: tuple[FloatArray | None, bool, int, str] | None = None,
    ) -> Answer:
        """Every backend in turn until one gives an answer that passes the verdict.

        ``first``: the first backend's result when the hot path already has it.
        """
        reasons: list[str] = []
        iterations = 0
        self._found = None
        self._memo: tuple[Any] | None = None
        for stage in self._stages:
            self._synced(stage)
            try:
                if first is not None:
                    thrusts, claims_met, its, note = first
                    first = None
                else:
                    thrusts, claims_met, its, note = self._solve_stage(stage, target)
            except ThrustAllocError as exc:
                reasons.append(f"{stage.backend}: {exc}")
                stage.reset()
                continue
            except Exception as exc:  # a backend's own error, never the caller's
                reasons.append(f"{stage.backend}: {type(exc).__name__}: {exc}")
                stage.reset()
                continue
            iterations += max(its, 0)
            if thrusts is None:
                reasons.append(f"{stage.backend}: {note}")
                stage.reset()
                continue
            check, detail = self._verdict.judge(
                thrusts, target, None if claims_met else stage.reach
            )
            why = "; ".join(reasons)
            if check is Check.MET:
                return thrusts, Status.OPTIMAL, iterations, "", stage.backend, why
            if check is Check.OUT_OF_REACH and not claims_met:
                if huge:
                    message = (
                        f"demand far outside the attainable set (largest component "
                        f"{self._size:.3g}, more than {HUGE_FACTOR:g} times what the rated "
                        "thrusts make in any component): answered for its direction "
                        "scaled to that size, "
                        f"{note or detail}"
                    )
                else:
                    message = f"demand outside the attainable set: {note or detail}"
                return thrusts, Status.SATURATED, iterations, message, stage.backend, why
            if check is Check.OUT_OF_REACH:
                detail = "said optimal but the thrusts miss the demand"
            reasons.append(f"{stage.backend}: {detail}")
            stage.reset()
        why = "; ".join(reasons)
        if self._found is not None:
            name, thrusts = self._found
            return (
                thrusts,
                Status.OPTIMAL,
                iterations,
                f"answered by the feasibility check on {name}",
                name,
                why,
            )
        return (
            np.array(self._f_min_now),
            Status.FAILED,
            iterations,
            f"no backend gave a usable answer; the command is f_min. {why}",
            "",
            why,
        )

    def _solved_rows(
        self,
        W: FloatArray,
        first: tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray],
        note: Any = None,
        directions: FloatArray | None = None,
        checked: Any = None,
        big: np.ndarray | None = None,
    ) -> BatchRows:
        """The batch statuses of the first backend's answers (``first``) for ``W``.

        See :func:`~thrustalloc.allocators.rows.solved_rows`: rows the vectorised
        verdict does not settle take the chain, one by one.
        """
        stage_reach = self._stages[0].reach
        reach = None
        if stage_reach is not None:

            def reach(wrench: FloatArray) -> ReachResult:
                with self._lock:  # the reach LPs are solver state; each row is a new demand
                    self._memo = None
                    return stage_reach(wrench)

        return solved_rows(
            self._verdict,
            W,
            first,
            reach,
            self._huge,
            self._answer_rows,
            note,
            directions,
            checked,
            big,
        )

    # ------------------------------------------------------------------ reach check
    def _reach_check(self, backend: str) -> Any:
        """The reach function for answers of ``backend`` (None without reach LPs)."""
        if not self._reach_lps:
            return None
        own = family(backend)

        def reach(wrench: FloatArray) -> ReachResult:
            if self._memo is None:  # one check per demand, whatever the backends
                self._memo = (self._reach_solve(wrench),)
            found = self._memo[0]
            if found is not None and found[0] is False and found[2][0] == own:
                return None  # only a status as evidence, from the same family
            return None if found is None else (found[0], found[1], found[2][1])

        return reach

    def _reach_solve(self, wrench: FloatArray) -> Found | None:
        """Feasibility LPs on the bounds in force: whether ``wrench`` is within reach."""
        if self._reach_bounds != self._bounds_version:
            self._sync([p for _, p in self._reach_lps])
            self._reach_bounds = self._bounds_version
        found, answer = reach_solve(
            self._reach_lps, wrench, self._row_scale, self._f_scale, self._verdict
        )
        if answer is not None and self._found is None:
            self._found = answer
        return found


def as_weights(values: ArrayLike | None, n: int, what: str) -> NDArray[np.float64]:
    """Validated positive weight vector of length ``n`` (ones when ``values`` is None)."""
    if values is None:
        return np.ones(n)
    w = real_array(values, what, OptionError)
    if w.shape == (n,) and not np.all((w >= 1 / MAX_RATIO) & (w <= MAX_RATIO)):
        raise OptionError(
            f"{what}: expected {n} positive finite numbers in [1e-12, 1e12] (MAX_RATIO), "
            f"found {values!r}"
        )
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise OptionError(f"{what}: expected {n} positive finite numbers, found {values!r}")
    return locked(w)

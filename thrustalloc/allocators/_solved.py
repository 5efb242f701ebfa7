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
times the largest attainable one is certainly out of reach; it is solved from the
crash bases, as it is up to :data:`FAR_FACTOR` times that size and, beyond, for its
direction scaled to it (no solver sees a number beyond float precision's use). A
``saturated`` answer of the nearest wrench carries its own certificate
(:mod:`thrustalloc.allocators.certificate`), always against the demand itself.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from thrustalloc.allocation import Status
from thrustalloc.allocators._stages import Stage, as_weights, wrench_weights
from thrustalloc.allocators.base import HUGE_FACTOR, Allocator, Answer
from thrustalloc.allocators.batch import BatchRows
from thrustalloc.allocators.certificate import certify, certify_rows, not_nearest
from thrustalloc.allocators.reach import Found, family, reach_lps, reach_solve
from thrustalloc.allocators.rows import huge_scaled, solved_rows
from thrustalloc.allocators.verdict import Check, ReachResult
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.solvers import LP, Prepared, available_backends, get_backend

__all__ = ["SolvedAllocator", "Stage", "as_weights", "wrench_weights"]

FloatArray = NDArray[np.float64]

#: A huge demand is solved as it is up to ``FAR_FACTOR * HUGE_FACTOR`` times the
#: largest attainable component, beyond for its direction scaled to that size: there
#: any attainable wrench's weighted L1 error is within ``SATURATED_RTOL`` of the least
#: (``qp`` states its own, smaller, factor: an L2 error depends on the direction far
#: sooner).
FAR_FACTOR = 1e8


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
    #: The error of a saturated answer: weighted L2 (True) or L1 (False).
    _l2: ClassVar[bool] = False
    #: Huge demands are solved as they are up to this times ``HUGE_FACTOR`` x reach.
    _far_factor: ClassVar[float] = FAR_FACTOR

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
        # until then, and only the stages that solve pay (set past the sealing __setattr__)
        self.__dict__["_bounds_version"] = self.__dict__.get("_bounds_version", -1) + 1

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
        # a huge demand: first its direction at the size HUGE_FACTOR * reach on the first
        # backend, where the solvers are precise, held to the certificate for the demand
        # itself; when that is not the nearest answer, the demand itself (up to the far
        # size) through the chain
        scaled = self._through_chain(
            huge_scaled(wrench, self._size, self._huge),
            True,
            demand=wrench,
            stages=self._stages[:1],
        )
        if scaled[1] is not Status.FAILED:
            return scaled
        target = huge_scaled(wrench, self._size, self._huge * self._far_factor)
        found = self._through_chain(target, True, demand=wrench)
        why = f"at {HUGE_FACTOR:g} x reach: {scaled[5]}; as it is: {found[5]}"
        return (*found[:5], why)

    def _through_chain(
        self,
        target: FloatArray,
        huge: bool,
        first: tuple[FloatArray | None, bool, int, str] | None = None,
        demand: FloatArray | None = None,
        stages: Sequence[Stage] | None = None,
    ) -> Answer:
        """Every backend in turn until one gives an answer that passes the verdict.

        ``first``: the first backend's result when the hot path already has it;
        ``demand``: the demand when ``target`` is its direction scaled down; ``stages``:
        the backends to try (default: the whole chain).
        """
        demand = target if demand is None else demand
        reasons: list[str] = []
        iterations = 0
        self._found = None
        self._memo: tuple[Any] | None = None
        for stage in self._stages if stages is None else stages:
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
                bound, gap, near = self._certify(thrusts, demand, stage)
                if not near:
                    reasons.append(f"{stage.backend}: {not_nearest(gap + bound, bound)}")
                    stage.reset()
                    continue
                self._cert = (bound, gap)
                if huge:
                    how = "" if target is demand else "solved for its direction scaled down, "
                    message = (
                        f"demand far outside the attainable set (largest component "
                        f"{self._size:.3g}, more than {HUGE_FACTOR:g} times what the rated "
                        f"thrusts make in any component): {how}{note or detail}"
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

    def _certify(
        self, thrusts: FloatArray, demand: FloatArray, stage: Stage
    ) -> tuple[float, float, bool]:
        """The saturated answer's certificate (bound, gap, near) for ``demand``.

        Only the nearest-wrench answer is held to it; another saturation policy's
        answer carries the bound and its gap above it as information.
        """
        duals = stage.duals(demand) if stage.duals is not None else ()
        bound, gap, near = certify(
            self._verdict,
            thrusts,
            demand,
            self._wv,
            self._l2,
            self._f_ref,
            self._error_slack(),
            duals,
        )
        return bound, gap, near or getattr(self, "saturation", "nearest") != "nearest"

    def _error_slack(self) -> float:
        """The gap times the error (N²) a saturated answer may carry (0: none)."""
        return 0.0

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

        See :func:`~thrustalloc.allocators.rows.solved_rows` (saturated rows certified as by
        ``allocate()``): rows the vectorised verdict does not settle take the chain, one by one.
        """
        stage_reach = self._stages[0].reach
        reach = None
        if stage_reach is not None:

            def reach(wrench: FloatArray) -> ReachResult:
                with self._lock:  # the reach LPs are solver state; each row is a new demand
                    self._memo = None
                    return stage_reach(wrench)

        def certify(rows: np.ndarray) -> tuple[FloatArray, FloatArray, np.ndarray]:
            duals = None if directions is None else directions[rows]  # lp's, as its kernel
            how = (self._wv, self._l2, self._f_ref, self._error_slack())
            return certify_rows(self._verdict, first[0][rows], W[rows], *how, duals)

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
            certify,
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

r"""Saturation policies: what ``lp`` and ``qp`` answer when the demand is out of reach.

Option ``saturation`` of :class:`~thrustalloc.allocators.lp.LpAllocator` and
:class:`~thrustalloc.allocators.qp.QpAllocator`; it matters only for demands the
thrusters cannot make within the limits in force (status ``saturated``):

``"nearest"`` (default)
    The nearest attainable wrench: least weighted L1 error (``lp``) or least weighted
    L2 error (``qp``), torque rows divided by the characteristic length; then least
    fuel (``lp``) or the small regularisation (``qp``).
``"direction"``
    The wrench keeps the demand's direction, as direct allocation does (QCAT's
    ``dir_alloc``): the largest :math:`\lambda \in [0, 1]` with
    :math:`D F = \lambda C` within the limits, then least fuel (``lp``) or least
    weighted norm :math:`\lVert W_u (F - F_{pref}) / f_{max} \rVert` (``qp``) at that
    :math:`\lambda`. When no :math:`\lambda` works (thrusters stuck on, or ``f_min > 0``,
    can keep even :math:`\lambda = 0` out of reach) the answer is the ``"nearest"`` one
    and the message says so.
``"torque_first"``
    Lexicographic: the torque error as small as possible first, then the force error
    with the torque error held at its least value, then fuel (``lp``) or the weighted
    norm (``qp``) with both held. ``lp`` measures errors in L1, ``qp`` in L2.

All problems are neutral LPs and QPs in the allocator's scaled thrusts
``u = F / f_max`` (rated ``f_max``) and wrench rows ``W_v C / f_ref``; the largest
:math:`\lambda` needs a matrix that contains the demand, so it is one LP set up per
saturated call (on HiGHS when installed); the other steps are prepared once.
Whatever a policy answers goes through the allocator's verdict like any other answer:
``saturated`` needs the independent out-of-reach check.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from thrustalloc.errors import OptionError
from thrustalloc.solvers import LP, QP, Prepared, SolverStatus, available_backends, get_backend

__all__ = ["POLICIES", "check_policy", "largest_lambda", "policy_sweep"]

FloatArray = NDArray[np.float64]

#: The saturation policies, default first.
POLICIES = ("nearest", "direction", "torque_first")

#: Slack on an error held at its least value in a later step (relative; absolute in
#: scaled units, as lp's ``ERROR_ATOL``).
HOLD_RTOL = 1e-9
HOLD_ATOL = 1e-9

#: The least-torque step of ``qp``'s ``torque_first`` is regularised this much less
#: than qp's ``eps``: its minimiser fixes the torque the force step must keep, and a
#: torque off the optimal one along the attainable set's boundary costs force error.
TORQUE_EPS_FACTOR = 1e-4

#: ``lambda`` is used shrunk by this much, so the least-fuel/least-norm step has a
#: little room inside the attainable set (the direction is kept exactly).
LAMBDA_SHRINK = 1e-9


def check_policy(value: Any, who: str) -> str:
    """The policy name, or OptionError listing the valid ones."""
    if isinstance(value, str) and value in POLICIES:
        return value
    raise OptionError(f"{who}: unknown saturation policy {value!r}; valid: {', '.join(POLICIES)}")


def _one_shot_backend(stage_backend: str) -> str:
    """Backend for the per-call lambda LP: HiGHS if installed, else the stage's."""
    installed = available_backends("lp")
    if "highs" in installed:
        return "highs"
    return stage_backend if stage_backend in installed else installed[0]


def largest_lambda(
    M: FloatArray, b: FloatArray, lb: FloatArray, ub: FloatArray, backend: str
) -> tuple[float | None, FloatArray | None, int, str]:
    r"""The largest :math:`\lambda \in [0, 1]` with ``M u = lambda b``, ``lb <= u <= ub``.

    Returns
    -------
    lam : float or None
        None when no :math:`\lambda` in ``[0, 1]`` works (or the LP failed).
    u : ndarray or None
        Thrusts of that LP (scaled).
    iterations : int
    note : str
        The solver's status when it failed.
    """
    n = M.shape[1]
    lp = LP(
        np.concatenate([np.zeros(n), [-1.0]]),
        A_eq=np.hstack([M, -b[:, None]]),
        b_eq=np.zeros(M.shape[0]),
        lb=np.concatenate([lb, [0.0]]),
        ub=np.concatenate([ub, [1.0]]),
    )
    sol = get_backend(_one_shot_backend(backend)).prepare(lp).solve()
    if sol.status is not SolverStatus.OPTIMAL:
        return None, None, max(sol.iterations, 0), sol.raw_status
    lam = float(min(max(sol.x[-1], 0.0), 1.0)) + 0.0  # no -0
    return lam, sol.x[:n], max(sol.iterations, 0), ""


# ---------------------------------------------------------------------- lp
def lp_problems(
    policy: str,
    backend: str,
    M: FloatArray,
    cost: FloatArray,
    lb_u: FloatArray,
    ub_u: FloatArray,
    settings: Mapping[str, Any],
) -> tuple[Prepared, ...]:
    """The prepared problems the ``lp`` policy needs besides lp's own three."""
    if policy != "torque_first":
        return ()
    n = M.shape[1]
    b = get_backend(backend)
    A_err = np.hstack([M, -np.eye(6), np.eye(6)])  # M u - s+ + s- = b
    lb = np.concatenate([lb_u, np.zeros(12)])
    ub = np.concatenate([ub_u, np.full(12, np.inf)])
    torque = np.zeros(n + 12)
    torque[n : n + 3] = torque[n + 6 : n + 9] = 1.0
    force = np.zeros(n + 12)
    force[n + 3 : n + 6] = force[n + 9 : n + 12] = 1.0
    zero6 = np.zeros(6)
    first = b.prepare(LP(torque, A_eq=A_err, b_eq=zero6, lb=lb, ub=ub), **settings)
    second = b.prepare(
        LP(force, A_eq=A_err, b_eq=zero6, A_ub=torque[None, :], b_ub=[0.0], lb=lb, ub=ub),
        **settings,
    )
    fuel = np.concatenate([cost, np.zeros(12)])
    third = b.prepare(
        LP(
            fuel,
            A_eq=A_err,
            b_eq=zero6,
            A_ub=np.vstack([torque, force]),
            b_ub=[0.0, 0.0],
            lb=lb,
            ub=ub,
        ),
        **settings,
    )
    return first, second, third


def _hold(e: float) -> float:
    return e * (1 + HOLD_RTOL) + HOLD_ATOL


def lp_saturated(
    policy: str,
    problems: tuple[Prepared, ...],
    exact: Prepared,
    backend: str,
    M: FloatArray,
    b: FloatArray,
    bounds: tuple[FloatArray, FloatArray],
    units: tuple[float, float],
) -> tuple[FloatArray | None, int, str]:
    """Scaled thrusts of the ``direction`` or ``torque_first`` answer for ``lp``.

    ``units``: N·m and N per scaled unit of a torque and a force row. Returns
    ``(u or None, iterations, note)``; None means: use ``nearest``.
    """
    n = M.shape[1]
    if policy == "direction":
        lam, u, its, note = largest_lambda(M, b, *bounds, backend)
        if lam is None:
            return None, its, f"no thrusts make a wrench along the demand ({note})"
        sol = exact.solve(b_eq=(lam * (1 - LAMBDA_SHRINK)) * b)
        its += max(sol.iterations, 0)
        if sol.status is SolverStatus.OPTIMAL:
            u = sol.x
        return u, its, f"direction kept at lambda = {lam:.6g} of the demand"
    first, second, third = problems
    s1 = first.solve(b_eq=b)
    its = max(s1.iterations, 0)
    if s1.status is not SolverStatus.OPTIMAL:
        return None, its, f"least torque error: {s1.raw_status}"
    e_t = s1.objective
    s2 = second.solve(b_eq=b, b_ub=np.array([_hold(e_t)]))
    its += max(s2.iterations, 0)
    if s2.status is not SolverStatus.OPTIMAL:
        return s1.x[:n], its, _torque_note("L1", e_t, None, units)
    e_f = s2.objective
    s3 = third.solve(b_eq=b, b_ub=np.array([_hold(e_t), _hold(e_f)]))
    its += max(s3.iterations, 0)
    best = s3 if s3.status is SolverStatus.OPTIMAL else s2
    return best.x[:n], its, _torque_note("L1", e_t, e_f, units)


def _torque_note(norm: str, e_t: float, e_f: float | None, units: tuple[float, float]) -> str:
    text = f"torque first: {norm} torque error {e_t * units[0]:.6g} N·m"
    if e_f is not None:
        text += f", then {norm} force error {e_f * units[1]:.6g} N"
    return text


# ---------------------------------------------------------------------- qp
def qp_problems(
    policy: str,
    backend: str,
    M: FloatArray,
    wu2: FloatArray,
    eps: float,
    lb_u: FloatArray,
    ub_u: FloatArray,
    settings: Mapping[str, Any],
) -> tuple[Prepared, ...]:
    """The prepared problems the ``qp`` policy needs besides qp's own one."""
    if policy == "nearest":
        return ()
    n = M.shape[1]
    b = get_backend(backend)
    W = np.diag(wu2)
    norm = b.prepare(
        QP(2.0 * W, np.zeros(n), A_eq=M, b_eq=np.zeros(6), lb=lb_u, ub=ub_u), **settings
    )
    if policy == "direction":
        return (norm,)
    MT, MF = M[:3], M[3:]
    P1 = 2.0 * (MT.T @ MT + TORQUE_EPS_FACTOR * eps * W)
    first = b.prepare(QP(0.5 * (P1 + P1.T), np.zeros(n), lb=lb_u, ub=ub_u), **settings)
    P2 = 2.0 * (MF.T @ MF + eps * W)
    second = b.prepare(
        QP(0.5 * (P2 + P2.T), np.zeros(n), A_eq=MT, b_eq=np.zeros(3), lb=lb_u, ub=ub_u),
        **settings,
    )
    return norm, first, second


def qp_saturated(
    policy: str,
    problems: tuple[Prepared, ...],
    backend: str,
    M: FloatArray,
    b: FloatArray,
    q_norm: FloatArray,
    q_reg: FloatArray,
    bounds: tuple[FloatArray, FloatArray],
    units: tuple[float, float],
) -> tuple[FloatArray | None, int, str]:
    """Scaled thrusts of the ``direction`` or ``torque_first`` answer for ``qp``.

    ``q_norm`` is the linear cost of the least-norm step (``-2 W_u^2 u_pref``),
    ``q_reg`` the regularisation's (``eps`` times it), ``units`` N·m and N per scaled
    unit of a torque and a force row. Returns ``(u or None, iterations, note)``; None
    means: use ``nearest``.
    """
    norm = problems[0]
    if policy == "direction":
        lam, u, its, note = largest_lambda(M, b, *bounds, backend)
        if lam is None:
            return None, its, f"no thrusts make a wrench along the demand ({note})"
        sol = norm.solve(q=q_norm, b_eq=(lam * (1 - LAMBDA_SHRINK)) * b)
        its += max(sol.iterations, 0)
        if sol.status is SolverStatus.OPTIMAL:
            u = sol.x
        return u, its, f"direction kept at lambda = {lam:.6g} of the demand"
    _, first, second = problems
    MT, MF = M[:3], M[3:]
    s1 = first.solve(q=-2.0 * (MT.T @ b[:3]) + TORQUE_EPS_FACTOR * q_reg)
    its = max(s1.iterations, 0)
    if s1.status is not SolverStatus.OPTIMAL:
        return None, its, f"least torque error: {s1.raw_status}"
    u = s1.x
    torque = MT @ u
    s2 = second.solve(q=-2.0 * (MF.T @ b[3:]) + q_reg, b_eq=torque)
    its += max(s2.iterations, 0)
    if s2.status is SolverStatus.OPTIMAL:
        u = s2.x
        s3 = norm.solve(q=q_norm, b_eq=M @ u)
        its += max(s3.iterations, 0)
        if s3.status is SolverStatus.OPTIMAL:
            u = s3.x
    e_t = float(np.linalg.norm(MT @ u - b[:3]))
    e_f = float(np.linalg.norm(MF @ u - b[3:]))
    return u, its, _torque_note("L2", e_t, e_f, units)


# ---------------------------------------------------------------------- sweep
def policy_sweep(
    config: Any,
    wrench: Any,
    scales: Any,
    allocators: tuple[str, ...] = ("lp", "qp"),
    policies: tuple[str, ...] = POLICIES,
    **options: Any,
) -> list[dict[str, Any]]:
    """Every policy of every allocator on ``wrench`` scaled by each of ``scales``.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    wrench : array_like, shape (6,)
        The demand ``C`` to scale.
    scales : sequence of float
        Factors ``k``; the demand is ``k C``.
    allocators, policies : tuple of str
        What to compare.
    **options
        Further options of every allocator (e.g. ``backend``).

    Returns
    -------
    list of dict
        One record per (allocator, policy, scale): ``allocator``, ``policy``,
        ``scale``, ``status``, ``fuel`` (N), ``torque_error`` (N·m), ``force_error``
        (N), ``angle_deg`` (between the achieved and the demanded wrench, torque rows
        divided by the layout's characteristic length) and ``along`` (the achieved
        wrench's component along the demand, as a fraction of it).
    """
    from thrustalloc.allocators.base import allocator
    from thrustalloc.diagnostics import characteristic_length

    C = np.asarray(wrench, dtype=float)
    wv = np.array([1 / characteristic_length(config)] * 3 + [1.0] * 3)
    out = []
    for name in allocators:
        for policy in policies:
            alloc = allocator(name, config, saturation=policy, **options)
            for k in scales:
                a = alloc.allocate(k * C)
                w, d = wv * a.achieved, wv * (k * C)
                nw, nd = float(np.linalg.norm(w)), float(np.linalg.norm(d))
                cos = float(w @ d) / (nw * nd) if nw > 0 and nd > 0 else 1.0
                out.append(
                    {
                        "allocator": name,
                        "policy": policy,
                        "scale": float(k),
                        "status": a.status.value,
                        "fuel": a.fuel,
                        "torque_error": a.residual_torque,
                        "force_error": a.residual_force,
                        "angle_deg": float(np.degrees(np.arccos(min(1.0, max(-1.0, cos))))),
                        "along": float(w @ d) / nd**2 if nd > 0 else 1.0,
                    }
                )
    return out

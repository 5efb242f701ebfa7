r"""Compiled branch and bound for semi-continuous variables on the simplex kernel (numba).

This module imports numba at import time; it is imported only when a
:class:`~thrustalloc.solvers.branch.SemiContinuous` search runs over a problem prepared
on the ``simplex`` backend.

The node LPs are the kernel's problem (:mod:`thrustalloc.solvers._simplex_kernel`)
with new bounds written into its ``F`` array: any basis dual feasible for one set of
bounds is so for every other, so each node starts from the basis the previous node
left, and its solve is a few dual pivots. Nodes are kept in preallocated arrays:

``codes`` (int8, ``(cap, n)``)
    per node and variable: 0 free (``lb <= x <= ub``), 1 off (``x = 0``), 2 on
    (``max(lb, s) <= x <= ub``);
``key`` (float64, ``cap``), ``tie`` (int64, ``cap``)
    the node's lower bound (its parent's LP value) and a tie-break (deeper first);
``heap`` (int64, ``cap``), ``free`` (int64, ``cap``)
    a binary heap of node slots by ``(key, tie)``, and the stack of unused slots;
``ti`` (int64)
    ``heap size, free slots, counter, nodes solved, cap (-1 none), incumbent found``;
``tf`` (float64)
    ``incumbent value, rtol``; and ``xbest`` (n), the incumbent.

Each solved node also fixes variables by reduced cost for its subtree: a variable at
0 whose reduced cost ``d_j`` times its threshold ``s_j`` lifts the node's bound past
the incumbent is fixed off, one at its upper bound whose ``-d_j ub_j`` does is fixed
on (the node's dual solution bounds every box inside the node's).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._simplex_kernel import HF, HI, INFEASIBLE, OPTIMAL, simplex

#: :func:`step` results.
DONE = 0  # the tree is closed (an incumbent, or none: infeasible)
MORE = 1  # the chunk of nodes is used up; call again
NODE_LIMIT = 2  # the node budget is used up
LP_TROUBLE = 3  # a node LP the kernel could not settle

#: A value within this of zero (or of its threshold) is taken as on it.
SNAP = 1e-9

_FREE, _OFF, _ON = 0, 1, 2


@njit(cache=True, nogil=True)
def _before(key, tie, a, b):  # pragma: no cover - compiled
    return key[a] < key[b] or (key[a] == key[b] and tie[a] < tie[b])


@njit(cache=True, nogil=True)
def _push(heap, key, tie, ti, slot):  # pragma: no cover - compiled
    k = ti[0]
    heap[k] = slot
    ti[0] = k + 1
    while k > 0:
        p = (k - 1) // 2
        if _before(key, tie, heap[k], heap[p]):
            t = heap[k]
            heap[k] = heap[p]
            heap[p] = t
            k = p
        else:
            break


@njit(cache=True, nogil=True)
def _pop(heap, key, tie, ti):  # pragma: no cover - compiled
    top = heap[0]
    size = ti[0] - 1
    ti[0] = size
    heap[0] = heap[size]
    k = 0
    while True:
        a = 2 * k + 1
        if a >= size:
            break
        if a + 1 < size and _before(key, tie, heap[a + 1], heap[a]):
            a += 1
        if _before(key, tie, heap[a], heap[k]):
            t = heap[k]
            heap[k] = heap[a]
            heap[a] = t
            k = a
        else:
            break
    return top


@njit(cache=True, nogil=True)
def _cut_rhs(a, beta, lb, ub, least, code, tiny):  # pragma: no cover - compiled
    """Least ``P = sum_{a_i > 0} a_i x_i`` of any point of the node with ``a x = beta``.

    ``s_i = max(least_i, lb_i)`` is the least nonzero value of a variable that may be
    nonzero (not off, ``s_i <= ub_i``); ``m+`` (``m-``) the least ``|a_i| s_i`` over
    those with ``a_i > 0`` (``< 0``), ``N = P - beta``. With ``beta > 0``: ``P > 0``,
    so ``P >= m+``; if ``m+ > beta`` then ``N > 0``, so ``N >= m-`` too. With
    ``beta < 0`` the same with the sides swapped. ``inf`` when no point exists.
    """
    mp = np.inf
    mn = np.inf
    for i in range(a.shape[0]):
        ai = a[i]
        if ai == 0.0 or code[i] == _OFF:
            continue
        s = max(least[i], lb[i])
        if s > ub[i] or s <= 0.0:
            s = 0.0 if s <= 0.0 else np.inf
        if ai > 0.0:
            mp = min(mp, ai * s)
        else:
            mn = min(mn, -ai * s)
    if beta > tiny:
        if mp <= beta:
            return beta
        return max(mp, mn + beta)
    if beta < -tiny:
        if mn <= -beta:
            return 0.0
        return max(mp, mn + beta)
    return 0.0


@njit(cache=True, nogil=True)
def _solve_node(F, iw, lb, ub, least, code, cut_a, cut_beta, tiny):  # pragma: no cover - compiled
    """Bounds and cut rows of a node into ``F``, then the kernel (again cold if unsettled).

    The last ``k = len(cut_beta)`` rows of the problem are ``-sum_{a_i > 0} a_i x_i
    <= -rhs`` for the rows ``a = cut_a[k]`` with ``a x = cut_beta[k]``.
    """
    N = iw[1]
    m = iw[0]
    olb = HF + N
    oub = HF + 2 * N
    for j in range(lb.shape[0]):
        c = code[j]
        lo = lb[j]
        hi = ub[j]
        if c == _OFF:
            hi = 0.0
        elif c == _ON:
            lo = max(lo, least[j])
        if lo > hi:
            return INFEASIBLE
        F[olb + j] = lo
        F[oub + j] = hi
    k = cut_beta.shape[0]
    ob = HF + 3 * N + m - k
    for r in range(k):
        rhs = _cut_rhs(cut_a[r], cut_beta[r], lb, ub, least, code, tiny)
        if rhs == np.inf:
            return INFEASIBLE
        F[ob + r] = -rhs
    st = simplex(F, iw)
    if st > 1:
        iw[3] = 0
        st = simplex(F, iw)
    return st


@njit(cache=True, nogil=True)
def _admissible(x, least, cap):  # pragma: no cover - compiled
    on = 0
    for j in range(least.shape[0]):
        if x[j] > SNAP:
            on += 1
            if x[j] < least[j] - SNAP:
                return False
    return cap < 0 or on <= cap


@njit(cache=True, nogil=True)
def _branch_var(x, lb, least, code, cap):  # pragma: no cover - compiled
    """The variable to branch on; -1 when ``x`` keeps every rule, -2 when more than
    ``cap`` are nonzero and every one of them is held on (no point of the node keeps
    the cap); as the Python search."""
    n = least.shape[0]
    best = -1.0
    i = -1
    on = 0
    for j in range(n):
        u = x[j]
        if u > SNAP:
            on += 1
            if u < least[j] - SNAP:
                score = min(u, least[j] - u) / max(least[j], SNAP)
                if score > best:
                    best = score
                    i = j
    if i >= 0 or cap < 0 or on <= cap:
        return i
    small = np.inf
    i = -2
    for j in range(n):  # too many fire: the smallest nonzero not forced on
        if x[j] > SNAP and lb[j] <= 0.0 and code[j] != _ON and x[j] < small:
            small = x[j]
            i = j
    return i


@njit(cache=True, nogil=True)
def _penalties(F, iw, r, v, up_to):  # pragma: no cover - compiled
    """Least rises of the LP value when the basic variable of row ``r`` (value ``v``)
    goes down to 0 or up to ``up_to``: its value change times the first dual ratio
    (one dual simplex step from the node's basis; a lower bound on the child's LP).

    Returns ``(down, up)``; 0 where no entering variable was found (no claim).
    """
    m = iw[0]
    N = iw[1]
    o_lb = HF + N
    o_ub = HF + 2 * N
    o_binv = HF + 4 * N + m
    o_d = o_binv + m * m
    o_a = o_d + N
    o_state = HI + m
    t_down = np.inf  # x_p above its new upper bound 0: sigma = -1
    t_up = np.inf  # x_p below its new lower bound: sigma = +1
    for j in range(N):
        s = iw[o_state + j]
        if s == 0 or F[o_lb + j] == F[o_ub + j]:
            continue
        a = 0.0
        for k in range(m):
            a += F[o_binv + r * m + k] * F[o_a + k * N + j]
        if abs(a) <= 1e-11:
            continue
        dj = F[o_d + j]
        low = s == 1 or s == 3
        dd = dj if low else -dj
        if dd < 0.0:
            dd = 0.0
        t = dd / abs(a)
        # eligible for sigma = +1: at a lower bound with a < 0, at an upper with a > 0
        if (low and a < 0.0) or (not low and a > 0.0):
            t_up = min(t_up, t)
        else:
            t_down = min(t_down, t)
    down = v * t_down if t_down < np.inf else 0.0
    up = (up_to - v) * t_up if t_up < np.inf else 0.0
    return down, up


@njit(cache=True, nogil=True)
def _choose(F, iw, x, lb, least, code, cap, pen):  # pragma: no cover - compiled
    """Branching variable by the product of its two penalties (``pen`` gets them);
    the most violated one when no penalty says more; -1 when ``x`` keeps every rule."""
    i = _branch_var(x, lb, least, code, cap)
    pen[0] = 0.0
    pen[1] = 0.0
    if i < 0:
        return i
    if not (x[i] < least[i] - SNAP):
        return i  # a cap branch: the variable is nonzero and keeps its threshold
    m = iw[0]
    n = least.shape[0]
    best = -1.0
    for r in range(m):
        j = iw[HI + r]
        if j >= n:
            continue
        u = x[j]
        if not (u > SNAP and u < least[j] - SNAP):
            continue
        down, up = _penalties(F, iw, r, u, max(least[j], lb[j]))
        score = max(down, 1e-12) * max(up, 1e-12)
        if score > best:
            best = score
            i = j
            pen[0] = down
            pen[1] = up
    return i


@njit(cache=True, nogil=True)
def start(F, iw, lb, ub, least, cut_a, cut_beta, guesses, codes, key, tie, heap, free, ti, tf, xbest, rtol):  # pragma: no cover - compiled
    """Reset the tree, try each guessed pattern (rows of ``guesses``) for an incumbent,
    and put the root in the heap. Returns the node LPs solved."""
    n = lb.shape[0]
    cap_nodes = key.shape[0]
    for k in range(cap_nodes):
        free[k] = cap_nodes - 1 - k
    ti[0] = 0
    ti[1] = cap_nodes
    ti[2] = 0
    ti[3] = 0
    ti[5] = 0
    tf[0] = np.inf
    tf[1] = rtol
    o_x = HF + 3 * iw[1] + iw[0]
    trial = codes[free[ti[1] - 1]]
    for g in range(guesses.shape[0]):
        ok = True
        for j in range(n):
            trial[j] = _ON if guesses[g, j] else _OFF
            if not guesses[g, j] and lb[j] > 0.0:
                ok = False
        if not ok:
            continue
        st = _solve_node(F, iw, lb, ub, least, trial, cut_a, cut_beta, tf[2])
        ti[3] += 1
        if st == OPTIMAL and F[2] < tf[0] and _admissible(F[o_x : o_x + n], least, ti[4]):
            tf[0] = F[2]
            ti[5] = 1
            for j in range(n):
                xbest[j] = F[o_x + j]
    ti[1] -= 1
    root = free[ti[1]]
    for j in range(n):
        codes[root, j] = _FREE
    key[root] = -np.inf
    tie[root] = 0
    _push(heap, key, tie, ti, root)
    return ti[3]


@njit(cache=True, nogil=True)
def step(F, iw, lb, ub, least, cut_a, cut_beta, codes, key, tie, heap, free, ti, tf, xbest, max_nodes, chunk):  # pragma: no cover - compiled
    """Process up to ``chunk`` nodes, best bound first; a status code (see the module)."""
    n = lb.shape[0]
    N = iw[1]
    m = iw[0]
    o_x = HF + 3 * N + m
    o_d = HF + 4 * N + m + m * m
    o_state = HI + m
    rtol = tf[1]
    done = 0
    pen = np.zeros(2)
    while ti[0] > 0:
        best = tf[0]
        thr = best - rtol * abs(best) if best < np.inf else np.inf
        top = heap[0]
        if key[top] >= thr:
            return DONE
        if ti[3] >= max_nodes:
            return NODE_LIMIT
        if done >= chunk:
            return MORE
        slot = _pop(heap, key, tie, ti)
        code = codes[slot]
        st = _solve_node(F, iw, lb, ub, least, code, cut_a, cut_beta, tf[2])
        ti[3] += 1
        done += 1
        if st == INFEASIBLE:
            free[ti[1]] = slot
            ti[1] += 1
            continue
        if st != OPTIMAL:
            free[ti[1]] = slot
            ti[1] += 1
            return LP_TROUBLE
        obj = F[2]
        if obj >= thr:
            free[ti[1]] = slot
            ti[1] += 1
            continue
        x = F[o_x : o_x + n]
        i = _choose(F, iw, x, lb, least, code, ti[4], pen)
        if i == -2:
            free[ti[1]] = slot
            ti[1] += 1
            continue
        if i < 0:
            tf[0] = obj
            ti[5] = 1
            for j in range(n):
                xbest[j] = x[j]
            free[ti[1]] = slot
            ti[1] += 1
            continue
        if ti[5] == 1:  # fix by reduced cost, for the subtree
            for j in range(n):
                if code[j] != _FREE or j == i or lb[j] > 0.0:
                    continue
                s = iw[o_state + j]
                dj = F[o_d + j]
                if s == 1 and dj > 0.0 and obj + dj * max(least[j] - lb[j], 0.0) >= thr:
                    code[j] = _OFF
                elif s == 2 and dj < 0.0 and obj - dj * ub[j] >= thr:
                    code[j] = _ON
        # children: on (in this slot) and, when x_i may be 0, off (a new slot); each
        # bounded below by the node's value plus its penalty, dropped when that is
        # past the incumbent
        k_off = obj + pen[0]
        k_on = obj + pen[1]
        if lb[i] <= 0.0 and k_off < thr:
            ti[1] -= 1
            other = free[ti[1]]
            for j in range(n):
                codes[other, j] = code[j]
            codes[other, i] = _OFF
            key[other] = k_off
            ti[2] += 1
            tie[other] = -ti[2]
            _push(heap, key, tie, ti, other)
        if k_on < thr:
            code[i] = _ON
            key[slot] = k_on
            ti[2] += 1
            tie[slot] = -ti[2]
            _push(heap, key, tie, ti, slot)
        else:
            free[ti[1]] = slot
            ti[1] += 1
    return DONE

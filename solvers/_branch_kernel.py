r"""Compiled branch and bound for semi-continuous variables on the simplex kernel (numba).

This module imports numba at import time; it is imported only when a
:class:`~thrustalloc.solvers.branch.SemiContinuous` search runs over a problem prepared
on the ``simplex`` backend.

The node LPs are the kernel's problem (:mod:`thrustalloc.solvers._simplex_kernel`)
with new bounds written into its ``F`` array: any basis dual feasible for one set of
bounds is so for every other, so each node starts from the basis the previous node
left, and its solve is a few dual pivots. The data of a search, in few arrays:

``bnd`` (3, n): ``lb``, ``ub``, ``s`` (least nonzero value) of the variables;
``cuts`` (k, n + 1): the equality rows ``a`` of the strengthening rows and their
``beta``; ``codes`` (int8, ``(cap, n)``): per node slot and variable 0 free, 1 off
(``x = 0``), 2 on (``max(lb, s) <= x <= ub``); ``key`` (``cap``): the slot's lower
bound; ``links`` (int64, ``(3, cap)``): the binary heap of slots by ``(key, tie)``,
the stack of unused slots, the tie-breaks (deeper first); ``ti`` (int64): ``heap
size, unused slots, counter, nodes solved, cap (-1 none), incumbent found``; ``tf``:
``incumbent value, rtol, tiny`` then the incumbent (n).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._branch_bounds import FREE, OFF, ON, cut_rhs, penalties
from ._simplex_kernel import HF, HI, INFEASIBLE, OPTIMAL, simplex

#: :func:`step` results.
DONE = 0  # the tree is closed (an incumbent, or none: infeasible)
MORE = 1  # the chunk of nodes is used up; call again
NODE_LIMIT = 2  # the node budget is used up
LP_TROUBLE = 3  # a node LP the kernel could not settle

#: A value within this of zero (or of its threshold) is taken as on it.
SNAP = 1e-9


@njit(cache=True, nogil=True)
def _before(key, tie, a, b):  # pragma: no cover - compiled
    return key[a] < key[b] or (key[a] == key[b] and tie[a] < tie[b])


@njit(cache=True, nogil=True)
def _release(links, ti, slot):  # pragma: no cover - compiled
    links[1, ti[1]] = slot
    ti[1] += 1


@njit(cache=True, nogil=True)
def _push(links, key, ti, slot, parent_key):  # pragma: no cover - compiled
    heap = links[0]
    tie = links[2]
    key[slot] = parent_key
    ti[2] += 1
    tie[slot] = -ti[2]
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
def _pop(links, key, ti):  # pragma: no cover - compiled
    heap = links[0]
    tie = links[2]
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
def _solve_node(F, iw, bnd, code, cuts, tiny):  # pragma: no cover - compiled
    """Bounds and cut rows of a node into ``F``, then the kernel (again cold if unsettled).

    The last ``k = len(cuts)`` rows of the problem are ``-sum_{a_i > 0} a_i x_i
    <= -rhs`` for the rows ``a x = beta`` of ``cuts``.
    """
    lb = bnd[0]
    ub = bnd[1]
    least = bnd[2]
    n = lb.shape[0]
    N = iw[1]
    m = iw[0]
    olb = HF + N
    oub = HF + 2 * N
    for j in range(lb.shape[0]):
        c = code[j]
        lo = lb[j]
        hi = ub[j]
        if c == OFF:
            hi = 0.0
        elif c == ON:
            lo = max(lo, least[j])
        if lo > hi:
            return INFEASIBLE
        F[olb + j] = lo
        F[oub + j] = hi
    k = cuts.shape[0]
    ob = HF + 3 * N + m - k
    for r in range(k):
        rhs = cut_rhs(cuts[r, :n], cuts[r, n], lb, ub, least, code, tiny)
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
    """The variable to branch on, as the Python search does.

    -1 when ``x`` keeps every rule, -2 when more than ``cap`` are nonzero and every one
    of them is held on (no point of the node keeps the cap).
    """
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
        if x[j] > SNAP and lb[j] <= 0.0 and code[j] != ON and x[j] < small:
            small = x[j]
            i = j
    return i


@njit(cache=True, nogil=True)
def _choose(F, iw, x, lb, least, code, cap, pen):  # pragma: no cover - compiled
    """The branching variable: the largest product of its two penalties (into ``pen``).

    The most violated one when no penalty says more; -1 or -2 as :func:`_branch_var`.
    """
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
        down, up = penalties(F, iw, r, u, max(least[j], lb[j]))
        score = max(down, 1e-12) * max(up, 1e-12)
        if score > best:
            best = score
            i = j
            pen[0] = down
            pen[1] = up
    return i


@njit(cache=True, nogil=True)
def start(F, iw, bnd, cuts, guesses, codes, key, links, ti, tf):  # pragma: no cover - compiled
    """Reset the tree and put the root in the heap; the node LPs solved.

    Each guessed pattern (a row of ``guesses``: 1 on, 0 off) is solved first, for an
    incumbent.
    """
    lb = bnd[0]
    n = lb.shape[0]
    cap_nodes = key.shape[0]
    for k in range(cap_nodes):
        links[1, k] = cap_nodes - 1 - k
    ti[0] = 0
    ti[1] = cap_nodes
    ti[2] = 0
    ti[3] = 0
    ti[5] = 0
    tf[0] = np.inf
    o_x = HF + 3 * iw[1] + iw[0]
    ti[1] -= 1
    root = links[1, ti[1]]
    trial = codes[root]
    for g in range(guesses.shape[0]):
        ok = True
        for j in range(n):
            trial[j] = ON if guesses[g, j] else OFF
            if not guesses[g, j] and lb[j] > 0.0:
                ok = False
        if not ok:
            continue
        st = _solve_node(F, iw, bnd, trial, cuts, tf[2])
        ti[3] += 1
        if st == OPTIMAL and F[2] < tf[0] and _admissible(F[o_x : o_x + n], bnd[2], ti[4]):
            tf[0] = F[2]
            ti[5] = 1
            tf[3 : 3 + n] = F[o_x : o_x + n]
    trial[:] = FREE
    _push(links, key, ti, root, -np.inf)
    return ti[3]


@njit(cache=True, nogil=True)
def _fix(F, iw, bnd, code, i, obj, thr):  # pragma: no cover - compiled
    """Fix variables of the node's subtree by reduced cost.

    A variable at 0 whose reduced cost ``d_j`` times its threshold ``s_j`` lifts the
    node's bound to the incumbent is fixed off, one at its upper bound whose ``-d_j
    ub_j`` does is fixed on (the node's dual solution bounds every box inside it).
    """
    lb = bnd[0]
    m = iw[0]
    o_d = HF + 4 * iw[1] + m + m * m
    for j in range(lb.shape[0]):
        if code[j] != FREE or j == i or lb[j] > 0.0:
            continue
        s = iw[HI + m + j]
        dj = F[o_d + j]
        if s == 1 and dj > 0.0 and obj + dj * max(bnd[2, j] - lb[j], 0.0) >= thr:
            code[j] = OFF
        elif s == 2 and dj < 0.0 and obj - dj * bnd[1, j] >= thr:
            code[j] = ON


@njit(cache=True, nogil=True)
def step(F, iw, bnd, cuts, codes, key, links, ti, tf, max_nodes, chunk):  # pragma: no cover
    """Process up to ``chunk`` nodes, best bound first; a status code (see the module)."""
    lb = bnd[0]
    n = lb.shape[0]
    o_x = HF + 3 * iw[1] + iw[0]
    done = 0
    pen = np.zeros(2)
    while ti[0] > 0:
        best = tf[0]
        thr = best - tf[1] * abs(best) if best < np.inf else np.inf
        if key[links[0, 0]] >= thr:
            return DONE
        if ti[3] >= max_nodes:
            return NODE_LIMIT
        if done >= chunk:
            return MORE
        slot = _pop(links, key, ti)
        code = codes[slot]
        st = _solve_node(F, iw, bnd, code, cuts, tf[2])
        ti[3] += 1
        done += 1
        if st != OPTIMAL:
            _release(links, ti, slot)
            if st == INFEASIBLE:
                continue
            return LP_TROUBLE
        obj = F[2]
        x = F[o_x : o_x + n]
        i = -2 if obj >= thr else _choose(F, iw, x, lb, bnd[2], code, ti[4], pen)
        if i < 0:
            if i == -1:  # keeps every rule: the new incumbent
                tf[0] = obj
                ti[5] = 1
                tf[3 : 3 + n] = x
            _release(links, ti, slot)
            continue
        if ti[5] == 1:
            _fix(F, iw, bnd, code, i, obj, thr)
        # children: off (a new slot, when x_i may be 0) and on (this slot), each bounded
        # below by the node's value plus its penalty, dropped when that reaches the
        # incumbent
        if lb[i] <= 0.0 and obj + pen[0] < thr:
            ti[1] -= 1
            other = links[1, ti[1]]
            codes[other] = code
            codes[other, i] = OFF
            _push(links, key, ti, other, obj + pen[0])
        if obj + pen[1] < thr:
            code[i] = ON
            _push(links, key, ti, slot, obj + pen[1])
        else:
            _release(links, ti, slot)
    return DONE

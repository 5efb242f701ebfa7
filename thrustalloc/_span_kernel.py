"""The positive-span test of many subsets, compiled by numba.

:func:`positively_spanning` is the loop of
``thrustalloc.spanning.subset_positive_span``: a rank-6 subset positively spans
R^6 iff no hyperplane spanned by 5 of its columns has all of its columns on one closed
side. For each subset it walks its 5-subsets in order and stops at the first one-sided
hyperplane, so most subsets that do not span cost a few lookups, not all of them.

This module imports numba at import time; :mod:`thrustalloc.spanning` imports it on
first use and falls back to its numpy loop without numba. The machine code is cached
on disk by numba, so only the first run in a fresh cache compiles (about 2 s).
"""

from __future__ import annotations

from typing import Any

from numba import njit

__all__ = ["positively_spanning"]


@njit(cache=True, nogil=True)
def positively_spanning(
    subsets: Any, pos: Any, neg: Any, binom: Any, bits: Any, out: Any
) -> None:  # pragma: no cover - compiled
    """Write into ``out[r]`` whether subset ``r`` has no one-sided 5-column hyperplane.

    Parameters
    ----------
    subsets : ndarray of int, shape (k, size)
        Thruster indices of each subset, ascending along a row (size >= 5).
    pos, neg : ndarray of int64, shape (C(n, 5),)
        Bit masks of the columns strictly on each side of the hyperplane of each
        5-subset, in colex order; -1 (every bit) for a 5-subset of rank below 5.
    binom : ndarray of int64, shape (n + 1, 5)
        ``binom[c, i] = C(c, i + 1)``: the colex rank of ``c_0 < ... < c_4`` is
        ``sum_i binom[c_i, i]``.
    bits : ndarray of int64, shape (n,)
        ``1 << i``.
    out : ndarray of bool, shape (k,)
        Written.
    """
    m, size = subsets.shape
    for r in range(m):
        row = subsets[r]
        smask = 0
        for i in range(size):
            smask |= bits[row[i]]
        ok = True
        a = 0
        while ok and a < size - 4:
            ja = binom[row[a], 0]
            b = a + 1
            while ok and b < size - 3:
                jb = ja + binom[row[b], 1]
                c = b + 1
                while ok and c < size - 2:
                    jc = jb + binom[row[c], 2]
                    d = c + 1
                    while ok and d < size - 1:
                        jd = jc + binom[row[d], 3]
                        e = d + 1
                        while e < size:
                            j = jd + binom[row[e], 4]
                            if (smask & pos[j]) == 0 or (smask & neg[j]) == 0:
                                ok = False
                                break
                            e += 1
                        d += 1
                    c += 1
                b += 1
            a += 1
        out[r] = ok

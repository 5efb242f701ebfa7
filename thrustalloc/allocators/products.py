"""Products of many short rows with a small matrix, as the batch paths compute them.

A batch multiplies ``k`` rows (demands or thrusts, ``k`` up to millions) by a matrix of
a few rows (``D``, a pseudo-inverse). BLAS does it fastest in blocks of a few thousand
rows; on one large block a threaded BLAS wakes its threads, which on a loaded machine
costs more than the product, as does ``einsum``'s own loop at any size.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["ROWS_PER_PRODUCT", "cols_times", "rows_times"]

FloatArray = NDArray[np.float64]

#: Rows per BLAS call of :func:`rows_times`: small enough that BLAS stays on one thread.
ROWS_PER_PRODUCT = 2048


def rows_times(X: FloatArray, A: FloatArray) -> FloatArray:
    """``X @ A.T`` for many short rows ``X`` (k, p) and a small ``A`` (q, p).

    By BLAS in blocks of :data:`ROWS_PER_PRODUCT` rows: on a larger block a threaded
    BLAS wakes its threads, and for such skinny products that costs more than the
    product (20-50x slower measured on a loaded 2-core machine, as is ``einsum``'s own
    loop at any size).

    Examples
    --------
    >>> import numpy as np
    >>> rows_times(np.ones((3, 2)), np.array([[1.0, 2.0]])).ravel().tolist()
    [3.0, 3.0, 3.0]
    """
    k = X.shape[0]
    out = np.empty((k, A.shape[0]))
    At = np.ascontiguousarray(A.T)  # some stride orders miss BLAS (numpy's own loop)
    for a in range(0, k, ROWS_PER_PRODUCT):
        np.matmul(X[a : a + ROWS_PER_PRODUCT], At, out=out[a : a + ROWS_PER_PRODUCT])
    return out


def cols_times(A: FloatArray, X: FloatArray) -> FloatArray:
    """``A @ X.T`` as a contiguous (q, k) array: :func:`rows_times` with the rows as columns.

    For work along the long axis (a reduction over each row of ``X``'s answer is
    faster over the columns of a (q, k) array than over the rows of a (k, q) one).

    Examples
    --------
    >>> import numpy as np
    >>> cols_times(np.array([[1.0, 2.0]]), np.ones((3, 2))).tolist()
    [[3.0, 3.0, 3.0]]
    """
    k = X.shape[0]
    out = np.empty((A.shape[0], k))
    for a in range(0, k, ROWS_PER_PRODUCT):
        b = min(a + ROWS_PER_PRODUCT, k)
        out[:, a:b] = A @ X[a:b].T
    return out

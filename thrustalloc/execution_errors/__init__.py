r"""Execution-error study (Yue & Duan 2011, section 3): how thrust errors become wrench errors.

Each allocator turns a demanded wrench ``C`` into thrusts ``F``; the thrusters then
execute ``F + dF`` (or thrust along slightly wrong directions) and the spacecraft gets
``D (F + dF)``. The allocation error is

.. math:: E = C - D (F + dF) = (C - D F) - D\,dF .

The study draws many ``dF`` at once (vectorised over samples), reports the RMS of
``|E|`` beside its analytic value and the CDOP of the thrusters that take part, and
repeats this over allocators (:func:`monte_carlo`, :mod:`.study`) or over thruster
subsets for the pseudo-inverse (:func:`subset_study`, the paper's Table 2, :mod:`.table2`).
The error models are drawn in :mod:`.sampling`; the records are in :mod:`.records`.

Error models (``error=``)
-------------------------
``"additive"``
    ``dF_i ~ N(0, sigma^2)`` (N) on the *active* thrusters only, those with
    ``|F_i| > ACTIVE_RTOL * f_max_i`` (:attr:`Allocation.active`): a thruster that is
    not fired makes no error, and the paper's CDOP counts the thrusters taking part.
    Prediction: :math:`\mathrm{E}|E|^2 = |C - DF|^2 + \sigma^2\,\mathrm{CDOP}^2`.
``"proportional"``
    ``dF_i = F_i * eps_i``, ``eps_i ~ N(0, sigma^2)`` (``sigma`` relative, e.g. 0.01 for
    1 %). Prediction: :math:`|C - DF|^2 + \sigma^2 \sum_i F_i^2 \lVert h_i \rVert^2`.
``"direction"``
    Each thrust direction is tilted by exactly ``angle`` (rad) towards a uniformly
    random azimuth around it (a misalignment cone); magnitudes are exact. With
    :math:`M_i = [[r_i]_\times; I]`, :math:`r_i = d_i - c`, the prediction is
    :math:`|C - DF - (\cos\theta - 1) DF|^2 + \tfrac{\sin^2\theta}{2} \sum_i F_i^2
    (2|r_i|^2 + 3 - \lVert h_i \rVert^2)`.

Errors are not clipped to the thrust limits: the model is the paper's linear one. The
pseudo-inverse's ``out_of_limits`` answers are simulated as the paper does and keep
their status in the records.

Reproducibility: every run of one demand (index ``k``) draws from
``numpy.random.default_rng([seed, k])``, so each allocator sees the same random stream
for a demand, and results do not depend on which allocators are listed.
"""

from __future__ import annotations

from thrustalloc.execution_errors.records import MonteCarloRecord, SubsetGroupRecord
from thrustalloc.execution_errors.sampling import (
    ERROR_MODELS,
    predicted_mean_square,
    sample_errors,
)
from thrustalloc.execution_errors.study import monte_carlo
from thrustalloc.execution_errors.table2 import subset_study

__all__ = [
    "ERROR_MODELS",
    "MonteCarloRecord",
    "SubsetGroupRecord",
    "monte_carlo",
    "predicted_mean_square",
    "sample_errors",
    "subset_study",
]

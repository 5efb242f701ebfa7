r"""Statistics of the closed-loop CDOP study: how the errors of its runs go with CDOP.

:func:`cdop_statistics` takes the runs of :func:`~thrustalloc.sim.cdop_study.cdop_campaign`
(one row per run: its allocator, its mean active-set CDOP and its errors) and measures,
for each error of :data:`STATISTICS_OF`, the least-squares slope of error on CDOP, the
Pearson and Spearman correlations with 95 % intervals, and each allocator's mean; the
intervals come from a bootstrap that resamples the runs of each allocator (the
allocators are the strata: each keeps its number of runs in every resample).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["METRICS", "STATISTICS_OF", "cdop_statistics"]

#: The errors each run records, as the keys of ``SimResult.summary()``.
METRICS = (
    "rms_attitude_error_deg",
    "rms_position_error_m",
    "final_attitude_error_deg",
    "final_position_error_m",
)

#: What :func:`cdop_statistics` measures against CDOP: the errors and the fuel (N·s).
STATISTICS_OF = (*METRICS, "fuel_Ns")


def _slope(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares slope of ``y`` on ``x`` along the last axis."""
    xc = x - x.mean(axis=-1, keepdims=True)
    return (xc * (y - y.mean(axis=-1, keepdims=True))).sum(axis=-1) / (xc * xc).sum(axis=-1)


def _pearson(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Pearson's correlation of ``x`` and ``y`` along the last axis."""
    xc = x - x.mean(axis=-1, keepdims=True)
    yc = y - y.mean(axis=-1, keepdims=True)
    return (xc * yc).sum(axis=-1) / np.sqrt((xc * xc).sum(axis=-1) * (yc * yc).sum(axis=-1))


def _interval(values: np.ndarray) -> list[float]:
    """The 95 % percentile interval of bootstrap ``values``."""
    lo, hi = np.percentile(values, [2.5, 97.5])
    return [float(lo), float(hi)]


def _within(groups: list[np.ndarray], v: np.ndarray) -> np.ndarray:
    """``v`` less the mean of its group, for each group."""
    out = v.astype(float).copy()
    for g in groups:
        out[g] -= v[g].mean()
    return out


def _few_points_p(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sided p-value of Spearman's rho of a few points: exact, over every permutation.

    scipy's p-value comes from a t approximation, which says 0 for three points in
    order; of the 3! orderings of three points, two have |rho| = 1.
    """
    from itertools import permutations

    from scipy import stats

    if len(x) > 7:
        return float(stats.spearmanr(x, y)[1])
    rho = stats.spearmanr(x, y)[0]
    perm = [stats.spearmanr(x, y[list(p)])[0] for p in permutations(range(len(y)))]
    return float(np.mean(np.abs(perm) >= abs(rho) - 1e-12))


def _metric_statistics(
    labels: np.ndarray, x: np.ndarray, y: np.ndarray, n_boot: int, rng: np.random.Generator
) -> dict[str, Any]:
    from scipy import stats

    groups = [np.flatnonzero(labels == g) for g in dict.fromkeys(labels.tolist())]
    # resample the runs of each allocator (stratified bootstrap): one row per resample
    picks = [rng.choice(g, size=(n_boot, g.size)) for g in groups]
    means = np.stack([y[i].mean(axis=1) for i in picks], axis=1)
    xs, ys = x[np.hstack(picks)], y[np.hstack(picks)]
    ranks = _pearson(stats.rankdata(xs, axis=1), stats.rankdata(ys, axis=1))
    boot = np.stack([_slope(xs, ys), _pearson(xs, ys), ranks], axis=1)
    lo, hi = _interval(boot[:, 0])
    rho, p = stats.spearmanr(x, y)
    mean_x = np.array([x[g].mean() for g in groups])
    mean_y = np.array([y[g].mean() for g in groups])
    rho_a, p_a = stats.spearmanr(mean_x, mean_y)[0], _few_points_p(mean_x, mean_y)
    ci = np.percentile(means, [2.5, 97.5], axis=0)
    verdict = "rises" if lo > 0 else "falls" if hi < 0 else "no clear trend"
    within = _pearson(_within(groups, x), _within(groups, y)) if len(groups) < len(x) else None
    return {
        "slope": float(_slope(x, y)),
        "slope_ci95": [lo, hi],
        "pearson_r": float(_pearson(x, y)),
        "pearson_ci95": _interval(boot[:, 1]),
        "spearman_rho": float(rho),
        "spearman_ci95": _interval(boot[:, 2]),
        "spearman_p": float(p),
        "within_pearson_r": None if within is None else float(within),
        "allocator_spearman_rho": float(rho_a),
        "allocator_spearman_p": float(p_a),
        "error_with_cdop": verdict,
        "by_allocator": {
            str(labels[g[0]]): {
                "mean_cdop": float(mean_x[k]),
                "mean": float(mean_y[k]),
                "mean_ci95": [float(ci[0, k]), float(ci[1, k])],
            }
            for k, g in enumerate(groups)
        },
    }


def cdop_statistics(
    rows: Sequence[Mapping[str, Any]], *, n_boot: int = 2000, seed: int = 0
) -> dict[str, Any]:
    """How each quantity of :data:`STATISTICS_OF` goes with the mean active-set CDOP.

    Per quantity (a row without it is left out): the least-squares slope of it on CDOP
    over all runs with a 95 % interval from a bootstrap that resamples the runs of each
    allocator (``n_boot`` resamples, seeded); Pearson's correlation ``pearson_r`` and
    Spearman's rank correlation ``spearman_rho`` over the runs, each with its 95 %
    bootstrap interval, and Spearman's p-value; ``within_pearson_r``, Pearson's
    correlation of the runs' deviations from their allocator's means (how CDOP and the
    error go together inside one allocator; None with one run per allocator); Spearman's
    correlation over the allocators' means (a handful of points: a weak test, its
    p-value exact over the orderings of up to 7 allocators); each
    allocator's mean CDOP and mean error with its 95 % bootstrap interval; and
    ``error_with_cdop``: ``"rises"`` or ``"falls"`` when the slope's interval excludes 0,
    else ``"no clear trend"``.

    Examples
    --------
    >>> rows = [{"allocator": a, "mean_cdop": c + 0.01 * k, **dict.fromkeys(METRICS, c + 0.1 * k)}
    ...         for a, c in (("x", 2.0), ("y", 3.0)) for k in range(4)]
    >>> s = cdop_statistics(rows, n_boot=200)
    >>> s["rms_attitude_error_deg"]["error_with_cdop"], s["runs"], "fuel_Ns" in s
    ('rises', 8, False)
    >>> round(s["rms_attitude_error_deg"]["within_pearson_r"], 6)
    1.0
    """
    labels = np.array([str(r["allocator"]) for r in rows])
    x = np.array([float(r["mean_cdop"]) for r in rows])
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"runs": len(rows), "n_boot": n_boot, "seed": seed}
    for metric in STATISTICS_OF:
        if not rows or metric not in rows[0]:
            continue
        y = np.array([float(r[metric]) for r in rows])
        ok = np.isfinite(y) & np.isfinite(x)  # RMS errors of runs that never settled: NaN
        out[metric] = _metric_statistics(labels[ok], x[ok], y[ok], n_boot, rng)
        out[metric]["runs"] = int(ok.sum())
    return out

"""The closed-loop CDOP study: its statistics, its committed data, and the page quoting them."""

from __future__ import annotations

import importlib.util
import json
import math
import warnings
from itertools import permutations
from pathlib import Path

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.sim import run
from thrustalloc.sim.cdop_study import (
    METRICS,
    active_set_parts,
    baseline_errors,
    cdop_campaign,
    cdop_statistics,
    hold_scenario,
    study_allocators,
)
from thrustalloc.spanning import positive_span

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "guide" / "data"


def _rows(rng, groups):
    """Synthetic runs: (label, cdop, error mean, error spread, count) per allocator."""
    rows = []
    for label, c, mean, spread, count in groups:
        for k in range(count):
            rows.append(
                {
                    "allocator": label,
                    "mean_cdop": c + 0.01 * rng.normal(),
                    **{m: mean + spread * rng.normal() for m in METRICS},
                    "run": k,
                }
            )
    return rows


def _ranks(v):
    """Ranks of ``v``, tied values sharing the mean of their ranks."""
    order = np.argsort(v)
    r = np.empty(len(v))
    r[order] = np.arange(len(v))
    _, tie, count = np.unique(v, return_inverse=True, return_counts=True)
    return (np.bincount(tie, r) / count)[tie]


# ---------------------------------------------------------------------- statistics
def test_statistics_against_independent_computations():
    rng = np.random.default_rng(3)
    rows = _rows(rng, [("a", 2.0, 0.10, 0.02, 20), ("b", 3.0, 0.14, 0.02, 20)])
    s = cdop_statistics(rows, n_boot=400, seed=1)["rms_attitude_error_deg"]
    x = np.array([r["mean_cdop"] for r in rows])
    y = np.array([r["rms_attitude_error_deg"] for r in rows])
    assert s["slope"] == pytest.approx(np.polyfit(x, y, 1)[0], rel=1e-12)
    rho = np.corrcoef(_ranks(x), _ranks(y))[0, 1]  # Spearman: Pearson of the ranks
    assert s["spearman_rho"] == pytest.approx(rho, rel=1e-12)
    # the p-value against a permutation test of the same statistic
    perm = np.array(
        [np.corrcoef(_ranks(x), _ranks(rng.permutation(y)))[0, 1] for _ in range(4000)]
    )
    assert s["spearman_p"] == pytest.approx(np.mean(np.abs(perm) >= abs(rho)), abs=0.01)
    lo, hi = s["slope_ci95"]
    assert 0 < lo < s["slope"] < hi and s["error_with_cdop"] == "rises"
    for label, group in (("a", rows[:20]), ("b", rows[20:])):
        g = s["by_allocator"][label]
        values = [r["rms_attitude_error_deg"] for r in group]
        assert g["mean"] == pytest.approx(np.mean(values), rel=1e-12)
        half = 1.96 * np.std(values, ddof=1) / math.sqrt(len(values))
        assert g["mean_ci95"][0] == pytest.approx(g["mean"] - half, abs=0.35 * half)
        assert g["mean_ci95"][1] == pytest.approx(g["mean"] + half, abs=0.35 * half)


def test_statistics_say_when_there_is_no_trend_or_a_falling_one():
    rng = np.random.default_rng(4)
    flat = _rows(rng, [("a", 2.0, 0.1, 0.05, 15), ("b", 3.0, 0.1, 0.05, 15)])
    s = cdop_statistics(flat, n_boot=500)["rms_position_error_m"]
    assert s["slope_ci95"][0] < 0 < s["slope_ci95"][1] and s["error_with_cdop"] == "no clear trend"
    falling = _rows(rng, [("a", 2.0, 0.3, 0.01, 10), ("b", 3.0, 0.1, 0.01, 10)])
    assert cdop_statistics(falling, n_boot=200)["final_position_error_m"]["error_with_cdop"] == (
        "falls"
    )
    with_nan = [*flat, {**flat[0], "rms_position_error_m": math.nan}]
    assert cdop_statistics(with_nan, n_boot=50)["rms_position_error_m"]["runs"] == len(flat)


# ---------------------------------------------------------------------- the study's parts
def test_study_allocators_and_their_spanning():
    cfg = ta.load_config("paper16")
    variants = {label: (name, opts) for label, name, opts in study_allocators(cfg)}
    assert set(variants) == {"lp", "qp", "nullspace", "pinv", "pinv7"}
    subset = variants["pinv7"][1]["subset"]
    assert len(subset) == 7 and ta.cdop(cfg, subset) == pytest.approx(2.7422618, rel=1e-7)
    assert not positive_span(cfg, cfg.index(subset))  # why its answers leave the limits
    with warnings.catch_warnings():  # subset_size would warn of exactly that
        warnings.simplefilter("ignore")
        from thrustalloc.subset_search import smallest_cdop_subset

        assert sorted(cfg.names[i] for i in smallest_cdop_subset(cfg, 7)) == sorted(subset)


def test_baselines_parts_and_campaign_rows_agree():
    sc = hold_scenario(duration=20.0)
    variants = [("lp", "lp", {}), ("pinv", "pinv", {})]
    base = baseline_errors(sc, variants)
    assert base["lp"]["rms_attitude_error_deg"] < 1e-4 and base["lp"]["out_of_limits_steps"] == 0
    assert base["pinv"]["out_of_limits_steps"] == sc.steps
    rows = cdop_campaign(sc, variants, runs=2, seed=5)
    assert [(r["allocator"], r["run"]) for r in rows] == [
        ("lp", 0), ("lp", 1), ("pinv", 0), ("pinv", 1),
    ]  # fmt: skip
    assert rows[0]["rms_attitude_error_deg"] > 100 * base["lp"]["rms_attitude_error_deg"]
    assert rows[0]["rms_attitude_error_deg"] != rows[1]["rms_attitude_error_deg"]
    parts = active_set_parts(run(sc, ta.allocator("qp", sc.layout)), sc.layout)
    assert parts["torque_part"] < parts["force_part"] and 1 <= parts["thrusters"] <= 16
    assert parts["firing_cdop"] <= parts["cdop"] * 1.5
    # the random part of the torque error: sigma times the torque part of CDOP, less what
    # the cut at zero thrust takes away from the errors of small commands
    sigma = sc.errors.sigma
    assert 0.6 < parts["torque_spread"] / (sigma * parts["torque_part"]) < 1.05
    assert 0.6 < parts["force_spread"] / (sigma * parts["force_part"]) < 1.05
    exact = active_set_parts(
        run(sc.replace(errors=None), ta.allocator("qp", sc.layout)), sc.layout
    )
    # without errors only the solver's tolerance is left (qp: about 1e-9 N·m)
    assert max(exact[k] for k in ("torque_bias", "force_bias", "torque_spread")) < 1e-4 * sigma
    assert exact["firing_cdop"] == pytest.approx(exact["cdop"], rel=1e-12)


def test_correlations_and_their_intervals_against_independent_formulas():
    rng = np.random.default_rng(7)
    rows = _rows(
        rng, [("a", 2.0, 0.10, 0.03, 30), ("b", 2.5, 0.12, 0.03, 30), ("c", 3.0, 0.15, 0.03, 30)]
    )
    s = cdop_statistics(rows, n_boot=400, seed=2)["rms_attitude_error_deg"]
    x = np.array([r["mean_cdop"] for r in rows])
    y = np.array([r["rms_attitude_error_deg"] for r in rows])
    assert s["pearson_r"] == pytest.approx(np.corrcoef(x, y)[0, 1], rel=1e-12)
    assert s["pearson_ci95"][0] < s["pearson_r"] < s["pearson_ci95"][1]
    assert s["spearman_ci95"][0] < s["spearman_rho"] < s["spearman_ci95"][1]
    # within an allocator: the residuals of a least-squares fit of one mean per allocator
    dummies = np.repeat(np.eye(3), 30, axis=0)
    res_x = x - dummies @ np.linalg.lstsq(dummies, x, rcond=None)[0]
    res_y = y - dummies @ np.linalg.lstsq(dummies, y, rcond=None)[0]
    assert s["within_pearson_r"] == pytest.approx(np.corrcoef(res_x, res_y)[0, 1], rel=1e-9)


def test_pearson_interval_of_one_group_is_fishers():
    # one allocator: the stratified bootstrap is the plain one; for bivariate normal runs
    # its percentile interval of r is close to Fisher's z interval
    rng = np.random.default_rng(11)
    n, r_true = 400, 0.5
    x = rng.normal(size=n)
    y = r_true * x + math.sqrt(1 - r_true**2) * rng.normal(size=n)
    rows = [{"allocator": "a", "mean_cdop": a, "final_position_error_m": b} for a, b in zip(x, y)]
    s = cdop_statistics(rows, n_boot=1000, seed=3)["final_position_error_m"]
    r = np.corrcoef(x, y)[0, 1]
    half = 1.959964 / math.sqrt(n - 3)
    fisher = np.tanh([np.arctanh(r) - half, np.arctanh(r) + half])
    assert s["pearson_ci95"] == pytest.approx(fisher, abs=0.02)
    assert s["within_pearson_r"] == pytest.approx(r, rel=1e-12)  # one group: the same r


# ---------------------------------------------------------------------- the committed study
def _study():
    from thrustalloc.sim.cdop_study import read_rows

    rows = read_rows(DATA / "cdop_closed_loop.csv")
    summary = json.loads((DATA / "cdop_closed_loop.json").read_text(encoding="utf-8"))
    return rows, summary


def _script():
    spec = importlib.util.spec_from_file_location(
        "cdop_closed_loop", ROOT / "benchmarks" / "cdop_closed_loop.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def test_committed_study_is_complete_and_says_how_it_was_made():
    rows, summary = _study()
    script = _script()
    labels = [v["label"] for v in summary["allocators"]]
    assert labels == [v[0] for v in study_allocators(ta.load_config("paper16"))]
    assert summary["sigmas_N"] == list(script.SIGMAS)
    n = summary["runs_per_allocator"]
    assert [(r["sigma_N"], r["allocator"], r["run"]) for r in rows] == [
        (s, lb, k) for s in script.SIGMAS for lb in labels for k in range(n)
    ]
    assert summary["command"].startswith("python benchmarks/cdop_closed_loop.py")
    assert summary["scenario"]["duration_s"] == hold_scenario().duration
    assert summary["executing"] == [lb for lb, b in summary["baseline"].items()
                                    if b["out_of_limits_steps"] == 0]  # fmt: skip
    assert (ROOT / "docs" / "guide" / "cdop-closed-loop.png").stat().st_size > 20_000


def test_committed_rows_are_what_the_campaign_flies():
    """Runs 0 and 1 of lp and qp at the larger error, flown again: the same numbers."""
    rows, summary = _study()
    sigma = summary["sigmas_N"][0]
    sc = hold_scenario(sigma=sigma, duration=summary["scenario"]["duration_s"])
    variants = [v for v in study_allocators(sc.layout) if v[0] in ("lp", "qp")]
    again = cdop_campaign(sc, variants, runs=2, seed=summary["seed"])
    saved = {(r["allocator"], r["run"]): r for r in rows if r["sigma_N"] == sigma}
    for r in again:
        old = saved[(r["allocator"], r["run"])]
        assert r["out_of_limits_steps"] == old["out_of_limits_steps"]
        for k in ("mean_cdop", *METRICS, "fuel_Ns"):
            assert r[k] == pytest.approx(old[k], rel=1e-12, abs=0.0), (r["allocator"], k)


@pytest.mark.parametrize("group", ["executing", "all"])
def test_committed_statistics_are_those_of_the_committed_rows(group):
    """Slope, correlations and means of the JSON, recomputed from the CSV by other formulas."""
    rows, summary = _study()
    for sigma in summary["sigmas_N"]:
        mine = [r for r in rows if r["sigma_N"] == sigma]
        if group == "executing":
            mine = [r for r in mine if r["allocator"] in summary["executing"]]
        stats = summary["statistics"][f"{sigma:g}"][group]
        assert stats["runs"] == len(mine)
        x = np.array([r["mean_cdop"] for r in mine])
        for metric in (*METRICS, "fuel_Ns"):
            s = stats[metric]
            y = np.array([r[metric] for r in mine])
            assert s["slope"] == pytest.approx(np.polyfit(x, y, 1)[0], rel=1e-9)
            assert s["pearson_r"] == pytest.approx(np.corrcoef(x, y)[0, 1], rel=1e-9)
            rho = np.corrcoef(_ranks(x), _ranks(y))[0, 1]  # runs of one CDOP tie
            assert s["spearman_rho"] == pytest.approx(rho, rel=1e-9)
            lo, hi = s["pearson_ci95"]
            assert -1 <= lo <= s["pearson_r"] <= hi <= 1
            for label, g in s["by_allocator"].items():
                ys = [r[metric] for r in mine if r["allocator"] == label]
                assert g["mean"] == pytest.approx(np.mean(ys), rel=1e-12)
            # the allocators' means: rho and its exact p over every ordering of the means
            mx = _ranks(np.array([g["mean_cdop"] for g in s["by_allocator"].values()]))
            my = _ranks(np.array([g["mean"] for g in s["by_allocator"].values()]))
            rho = np.corrcoef(mx, my)[0, 1]
            perm = [np.corrcoef(mx, my[list(p)])[0, 1] for p in permutations(range(len(my)))]
            assert s["allocator_spearman_rho"] == pytest.approx(rho, rel=1e-12)
            assert s["allocator_spearman_p"] == pytest.approx(
                np.mean(np.abs(perm) >= abs(rho) - 1e-9)
            )
            lo, hi = s["slope_ci95"]
            verdict = "rises" if lo > 0 else "falls" if hi < 0 else "no clear trend"
            assert s["error_with_cdop"] == verdict


def test_the_page_shows_the_tables_of_the_committed_study():
    _, summary = _study()
    script = _script()
    page = (ROOT / "docs" / "guide" / "cdop-closed-loop.md").read_text(encoding="utf-8")
    start = page.index(script.MARK_BEGIN) + len(script.MARK_BEGIN)
    assert page[start : page.index(script.MARK_END)].strip() == script.markdown(summary)
    assert "cdop-closed-loop" in (ROOT / "docs" / "guide" / "index.md").read_text()
    assert "notebooks/cdop_closed_loop" in (ROOT / "docs" / "notebooks.md").read_text()


def test_what_the_page_says_holds_in_the_committed_study():
    """Each claim of the page's prose, checked against the committed data."""
    rows, summary = _study()
    big, small = (f"{s:g}" for s in summary["sigmas_N"])  # 1 % and 0.1 % of f_max
    sigma = dict(zip((big, small), summary["sigmas_N"]))
    three = ("lp", "qp", "nullspace")
    assert summary["executing"] == list(three)
    parts, stats = summary["parts_of_run_0"], summary["statistics"]
    # the method as the page states it
    f_max = float(ta.load_config("paper16").f_max[0])
    assert [s / f_max for s in summary["sigmas_N"]] == pytest.approx([0.01, 0.001])
    assert summary["runs_per_allocator"] == 64 and len(summary["allocators"]) == 5
    assert stats[big]["executing"]["n_boot"] == 2000
    sc = summary["scenario"]
    assert (sc["duration_s"], sc["control_period_s"], sc["dynamics_step_s"]) == (300, 0.1, 0.01)
    assert sc["integral_rates_rad_s"] == [0.01, 0.005] and sc["feedforward"]
    assert sc["orbit_radius_m"] == pytest.approx(6378137.0 + 400e3, abs=2e3)
    hold = hold_scenario()
    assert hold.body.mass == 50.0 and list(hold.initial.position) == [5.0, 0.0, 0.0]
    assert hold.target_attitude == pytest.approx(
        [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]
    )

    def by(s, metric):
        return stats[s]["executing"][metric]["by_allocator"]

    def mean(s, metric, label):
        return by(s, metric)[label]["mean"]

    # the torque error's spread is sigma times the torque part, a little less
    for s, low in ((big, 0.8), (small, 0.9)):
        for label in three:
            p = parts[s][label]
            assert low <= p["torque_spread"] / (sigma[s] * p["torque_part"]) <= 1.0
    # pooled: the pointing errors and the fuel rise, r clear of zero
    for s in (big, small):
        for metric in ("rms_attitude_error_deg", "final_attitude_error_deg", "fuel_Ns"):
            st = stats[s]["executing"][metric]
            assert st["error_with_cdop"] == "rises" and st["pearson_ci95"][0] > 0
    # inside an allocator: CDOP barely moves, and its deviations tell nothing
    for s in (big, small):
        for label in three:
            c = np.array([r["mean_cdop"] for r in rows if r["sigma_N"] == sigma[s]
                          and r["allocator"] == label])  # fmt: skip
            assert np.ptp(c) < 0.005 * c.mean()
        for metric in (*METRICS, "fuel_Ns"):
            st = stats[s]["executing"][metric]
            assert abs(st["within_pearson_r"]) < 0.2
            assert st["allocator_spearman_p"] >= 1 / 3 - 1e-12
    # lp against qp at 1 %: smallest CDOP, several times the pointing error, from a bias
    rms = "rms_attitude_error_deg"
    cdops = {lb: g["mean_cdop"] for lb, g in by(big, rms).items()}
    assert min(cdops, key=cdops.get) == "lp"
    assert mean(big, rms, "lp") > 5 * mean(big, rms, "qp")
    assert by(big, rms)["lp"]["mean_ci95"][0] > by(big, rms)["qp"]["mean_ci95"][1]
    lp, qp = parts[big]["lp"], parts[big]["qp"]
    assert abs(qp["torque_part"] / lp["torque_part"] - 1) < 0.1
    assert qp["force_part"] - lp["force_part"] > 3 * (qp["torque_part"] - lp["torque_part"])
    assert abs(qp["torque_spread"] / lp["torque_spread"] - 1) < 0.1
    assert lp["torque_bias"] > 100 * qp["torque_bias"]
    assert 0.5 < qp["force_bias"] / lp["force_bias"] < 2
    duration = summary["scenario"]["duration_s"]
    for s, (lo, hi) in ((big, (0.5, 2.0)), (small, (7.0, 13.0))):  # commands in sigmas
        per_thruster = mean(s, "fuel_Ns", "lp") / duration / parts[s]["lp"]["thrusters"]
        assert lo < per_thruster / sigma[s] < hi
    # at 0.1 %: the bias gone, lp and qp alike
    assert parts[small]["lp"]["torque_bias"] < 0.01 * lp["torque_bias"]
    lp_ci, qp_ci = by(small, rms)["lp"]["mean_ci95"], by(small, rms)["qp"]["mean_ci95"]
    assert lp_ci[0] < qp_ci[1] and qp_ci[0] < lp_ci[1]
    # nullspace: nearly all thrusters, twice the CDOP and torque part, 1.5-2.5 x the error
    null = parts[small]["nullspace"]
    assert null["thrusters"] > 14
    others = [parts[small][lb] for lb in ("lp", "qp")]
    assert 1.8 < null["cdop"] / np.mean([o["cdop"] for o in others]) < 2.2
    assert 1.8 < null["torque_part"] / np.mean([o["torque_part"] for o in others]) < 2.2
    for label in ("lp", "qp"):
        assert 1.5 < mean(small, rms, "nullspace") / mean(small, rms, label) < 2.5
    # position: rises at 0.1 % in the allocators' order, not at 1 %; qp the largest at 1 %
    for metric in ("rms_position_error_m", "final_position_error_m"):
        st = stats[small]["executing"][metric]
        assert st["error_with_cdop"] == "rises" and st["allocator_spearman_rho"] == 1.0
    assert stats[big]["executing"]["rms_position_error_m"]["error_with_cdop"] == "no clear trend"
    assert stats[big]["executing"]["final_position_error_m"]["error_with_cdop"] == "falls"
    pos = {lb: mean(big, "rms_position_error_m", lb) for lb in three}
    assert max(pos, key=pos.get) == "qp"
    assert max(three, key=lambda lb: parts[big][lb]["force_part"]) != "qp"
    assert max(three, key=lambda lb: parts[big][lb]["cdop"]) != "qp"
    # fuel: nullspace over three times lp's; lp and qp equal at 0.1 %, CDOPs 14 % apart
    for s in (big, small):
        assert mean(s, "fuel_Ns", "nullspace") > 3 * mean(s, "fuel_Ns", "lp")
    assert abs(mean(small, "fuel_Ns", "qp") / mean(small, "fuel_Ns", "lp") - 1) < 0.01
    c = by(small, "fuel_Ns")
    assert round(c["qp"]["mean_cdop"] / c["lp"]["mean_cdop"] - 1, 2) == 0.14
    # pinv7 points worst, as it does without errors; pinv's baseline is centimetres
    base = summary["baseline"]
    for s in (big, small):
        every = stats[s]["all"][rms]["by_allocator"]
        assert max(every, key=lambda lb: every[lb]["mean"]) == "pinv7"
        assert abs(every["pinv7"]["mean"] / base["pinv7"][rms] - 1) < 0.05
        pinv_pos = stats[s]["all"]["rms_position_error_m"]["by_allocator"]["pinv"]["mean"]
        assert base["pinv"]["rms_position_error_m"] > 0.5 * pinv_pos
    steps = round(duration / summary["scenario"]["control_period_s"])
    assert base["pinv"]["out_of_limits_steps"] == base["pinv7"]["out_of_limits_steps"] == steps
    assert 0.01 < base["pinv"]["rms_position_error_m"] < 0.1

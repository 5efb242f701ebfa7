import io
import json

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.diagnostics import column_norms_sq
from thrustalloc.execution_errors import predicted_mean_square, sample_errors, subset_study
from thrustalloc.execution_errors.progress import ProgressLine

# Agreement tolerance: 5 standard errors of the Monte Carlo estimate. For a Gaussian
# wrench error E with mean b and covariance S, |E|^2 has variance 2 tr(S^2) + 4 b'Sb;
# the mean of N samples has standard error sqrt(that / N), and the RMS (its square
# root) sqrt(.)/(2 RMS) by the delta method.
K_SE = 5.0


def additive_rms_se(config, result, sigma, samples):
    idx = list(result.active)
    S = sigma**2 * config.D[:, idx] @ config.D[:, idx].T
    b = -np.asarray(result.residual)
    var = 2 * np.trace(S @ S) + 4 * b @ S @ b
    rms = np.sqrt(b @ b + np.trace(S))
    return np.sqrt(var / samples) / (2 * rms)


def test_additive_error_rms_is_sigma_times_cdop_for_every_allocator(paper16, table1):
    sigma, samples = 2e-3, 20_000
    records = ta.monte_carlo(paper16, table1, error="additive", sigma=sigma, samples=samples)
    assert {r.allocator for r in records} == set(ta.available_allocators())
    allocs: dict = {}  # one allocator per name, given the demands in the study's order
    for r in records:
        alloc = allocs.setdefault(r.allocator, ta.allocator(r.allocator, paper16))
        result = alloc.allocate(table1.wrenches[table1.names.index(r.demand)])
        if result.valid and np.linalg.norm(result.residual) < 1e-12:
            assert r.predicted_rms == pytest.approx(sigma * r.cdop, rel=1e-9)
        assert r.cdop == pytest.approx(ta.cdop(paper16, result.active))
        se = additive_rms_se(paper16, result, sigma, samples)
        assert abs(r.rms_error - r.predicted_rms) <= K_SE * se, r
        # the reported standard error estimates the analytic one (10 % at N = 20000)
        assert r.rms_se == pytest.approx(se, rel=0.1)


@pytest.mark.parametrize(
    "error, kwargs", [("proportional", {"sigma": 0.05}), ("direction", {"angle": 0.02})]
)
def test_other_error_models_agree_with_their_prediction(paper16, table1, error, kwargs):
    records = ta.monte_carlo(paper16, table1, error=error, samples=20_000, seed=3, **kwargs)
    for r in records:
        assert r.rms_se > 0
        assert abs(r.rms_error - r.predicted_rms) <= K_SE * r.rms_se, r


def test_direction_error_on_an_off_centre_layout_agrees_with_prediction():
    from conftest import random_layout

    rng = np.random.default_rng(4)
    cfg = random_layout(rng, 12, f_max=2.0)
    cfg = cfg.with_com([0.1, -0.2, 0.3])
    demands = cfg.D @ rng.uniform(0.2, 1.0, size=(3, 12)).T
    records = ta.monte_carlo(
        cfg, demands.T, ["pinv"], error="direction", angle=0.1, samples=30_000, seed=1
    )
    for r in records:
        assert abs(r.rms_error - r.predicted_rms) <= K_SE * r.rms_se, r


def test_direction_samples_are_tilted_by_exactly_the_angle(paper16):
    theta = 0.05
    F = np.zeros(16)
    F[4] = 1.0
    E = sample_errors(
        paper16,
        F,
        [4],
        error="direction",
        size=theta,
        samples=500,
        rng=np.random.default_rng(0),
    )
    tilted = paper16.directions[4] - E[:, 3:]  # e' = e + delta, E_force = -delta
    np.testing.assert_allclose(np.linalg.norm(tilted, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(tilted @ paper16.directions[4], np.cos(theta), atol=1e-14)
    r = paper16.positions[4] - paper16.com
    np.testing.assert_allclose(-E[:, :3], np.cross(r, tilted - paper16.directions[4]), atol=1e-15)
    # azimuths are spread over the whole cone
    assert np.ptp(tilted[:, 1]) > 1.5 * np.sin(theta)


def test_additive_errors_hit_only_active_thrusters(paper16):
    active = [0, 3, 9]
    F = np.zeros(16)
    F[active] = 0.01
    E = sample_errors(
        paper16,
        F,
        active,
        error="additive",
        size=1e-3,
        samples=200,
        rng=np.random.default_rng(1),
    )
    # every error lies in the span of the active columns
    coef, *_ = np.linalg.lstsq(paper16.D[:, active], E.T, rcond=None)
    np.testing.assert_allclose(paper16.D[:, active] @ coef, E.T, atol=1e-15)
    assert np.linalg.matrix_rank(E) == 3


def test_prediction_formulas_against_direct_expectations(paper16):
    alloc = ta.allocator("pinv", paper16)
    result = alloc.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    idx = list(result.active)
    hsq = column_norms_sq(paper16)
    assert predicted_mean_square(paper16, result, error="additive", size=0.1) == pytest.approx(
        0.01 * hsq[idx].sum()
    )
    F = result.thrusts
    assert predicted_mean_square(paper16, result, error="proportional", size=0.1) == pytest.approx(
        0.01 * np.sum(F**2 * hsq)
    )


def test_seeded_and_reproducible(paper16, table1):
    a = ta.monte_carlo(paper16, table1, ["pinv"], samples=500, seed=7)
    b = ta.monte_carlo(paper16, table1, ["pinv"], samples=500, seed=7)
    c = ta.monte_carlo(paper16, table1, ["pinv"], samples=500, seed=8)
    assert [r.rms_error for r in a] == [r.rms_error for r in b]
    assert [r.rms_error for r in a] != [r.rms_error for r in c]
    # a demand's stream does not depend on the other allocators listed
    everything = ta.monte_carlo(paper16, table1, samples=500, seed=7)
    assert [r.rms_error for r in everything if r.allocator == "pinv"] == [r.rms_error for r in a]


def test_batches_do_not_change_the_answer(paper16, table1, monkeypatch):
    from thrustalloc.execution_errors import sampling as mc

    one = ta.monte_carlo(paper16, table1, ["pinv"], samples=1000, seed=2)
    monkeypatch.setattr(mc, "SAMPLE_BATCH", 300)
    many = ta.monte_carlo(paper16, table1, ["pinv"], samples=1000, seed=2)
    for x, y in zip(one, many):
        assert x.rms_error == pytest.approx(y.rms_error, rel=1e-12)


def test_allocator_instances_and_labels(paper16, table1):
    built = ta.allocator("pinv", paper16, subset=ta.smallest_cdop_subset(paper16, 8).tolist())
    (r, *_) = ta.monte_carlo(paper16, table1, [built], samples=200)
    assert r.allocator.startswith("pinv(subset=")
    assert r.active <= 8
    other = ta.load_config("paper16")
    with pytest.raises(ta.OptionError, match="another layout"):
        ta.monte_carlo(other, table1, [built], samples=200)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"error": "gaussian"}, "error model"),
        ({"sigma": -1.0}, "sigma"),
        ({"sigma": float("nan")}, "sigma"),
        ({"error": "direction"}, "angle"),
        ({"error": "direction", "angle": 0.1, "sigma": 0.1}, "angle"),
        ({"samples": 1}, "samples"),
        ({"samples": 2.5}, "samples"),
    ],
)
def test_bad_options_raise(paper16, table1, kwargs, fragment):
    with pytest.raises(ta.OptionError, match=fragment):
        ta.monte_carlo(paper16, table1, ["pinv"], **kwargs)


def test_bad_demands_raise(paper16):
    with pytest.raises(ta.DemandError, match="shape"):
        ta.monte_carlo(paper16, np.zeros((2, 5)), ["pinv"])


def test_progress_goes_to_stderr_only_when_asked():
    buf = io.StringIO()
    bar = ProgressLine(3, "montecarlo", True, stream=buf)
    for _ in range(3):
        bar.step("x")
    text = buf.getvalue()
    assert text.count("\r") == 3 and "3/3" in text and text.endswith("\n")
    quiet = io.StringIO()
    bar = ProgressLine(3, "montecarlo", False, stream=quiet)
    bar.step()
    assert quiet.getvalue() == ""


# ----------------------------------------------------------------- Table 2 study
def test_subset_study_groups_and_agreement(paper16, table1):
    sigma, samples = 1e-3, 3000
    records = subset_study(
        paper16, table1, (7, 8), sigma=sigma, samples=samples, subsets_per_group=4, seed=1
    )
    groups = {(g.size, round(g.cdop, 9)): g.subsets for g in ta.cdop_groups(paper16, [7, 8])}
    seen = {(r.size, round(r.cdop, 9)): r.subsets for r in records}
    assert seen == groups
    controllable = {
        (g.size, round(g.cdop, 9)): g.subsets for g in ta.controllable_cdop_groups(paper16, [7, 8])
    }
    for r in records:
        assert r.controllable == controllable.get((r.size, round(r.cdop, 9)), 0)
        assert r.sampled == 4
        assert abs(r.rms_error - r.predicted_rms) <= K_SE * r.rms_se, r
        assert r.active_cdop <= r.cdop + 1e-12
        assert r.predicted_rms == pytest.approx(sigma * r.active_cdop, rel=1e-9)
    assert all(r.controllable == 0 for r in records if r.size == 7)


def test_subset_study_is_reproducible(paper16, table1):
    kw = {"samples": 200, "subsets_per_group": 2, "seed": 5}
    a = subset_study(paper16, table1, (7,), **kw)
    b = subset_study(paper16, table1, (7,), **kw)
    assert [r.rms_error for r in a] == [r.rms_error for r in b]


# ----------------------------------------------------------------- plot
def test_figure_1_plot(paper16, table1, tmp_path):
    from thrustalloc.plots import plot_execution_error

    records = ta.monte_carlo(paper16, table1, samples=500)
    fig = plot_execution_error(records)
    ax = fig.axes[0]
    assert "CDOP" in ax.get_xlabel() and "N" in ax.get_ylabel()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("σ · CDOP" in t for t in labels)
    for name in ta.available_allocators():
        assert name in labels
    assert "hollow: not executable (out of limits / failed)" in labels  # pinv breaks them
    fig.savefig(tmp_path / "fig1.png")
    assert (tmp_path / "fig1.png").stat().st_size > 10_000
    records = subset_study(paper16, table1, (7, 8), samples=200, subsets_per_group=2)
    fig2 = plot_execution_error(records)
    labels = [t.get_text() for t in fig2.axes[0].get_legend().get_texts()]
    assert "7 thrusters" in labels


# ----------------------------------------------------------------- CLI
def test_cli_montecarlo_json(capsys, paper16):
    argv = ["montecarlo", "--allocators", "pinv", "--samples", "500", "--format", "json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 5
    assert {"allocator", "demand", "cdop", "rms_error", "predicted_rms", "rms_se"} <= set(rows[0])
    assert main(["montecarlo", "--subsets", "7", "--samples", "100", "--per-group", "1"]) == 0
    assert "pos. span" in capsys.readouterr().out


def test_cli_montecarlo_plot(capsys, tmp_path):
    out = tmp_path / "fig.png"
    argv = ["montecarlo", "--allocators", "pinv", "--samples", "200", "--plot", str(out)]
    assert main(argv) == 0
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["montecarlo", "nowhere.toml"], "nowhere.toml"),
        (["montecarlo", "--samples", "ten"], "--samples"),
        (["montecarlo", "--samples", "1"], "--samples"),
        (["montecarlo", "--sigma", "abc"], "--sigma"),
        (["montecarlo", "--sigma", "inf"], "--sigma"),
        (["montecarlo", "--sigma=-1"], "--sigma"),
        (["montecarlo", "--error", "direction", "--angle", "x"], "--angle"),
        (["montecarlo", "--angle", "1"], "--angle"),
        (["montecarlo", "--allocators", "pinv,magic"], "magic"),
        (["montecarlo", "--subsets", "7-x"], "--subsets"),
        (["montecarlo", "--subsets", "99"], "--subsets"),
        (["montecarlo", "--per-group", "0", "--subsets", "7"], "--per-group"),
        (["montecarlo", "--seed", "-3"], "--seed"),
        (["montecarlo", "--plot", "fig.bmp"], "bmp"),
        (["montecarlo", "--demands", "missing.csv"], "missing.csv"),
    ],
)
def test_cli_montecarlo_bad_input_exits_2(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert len(err.strip().splitlines()) == 1


def test_cli_monte_carlo_is_the_montecarlo_command(capsys):
    argv = ["--allocators", "pinv,lp", "--samples", "200", "--format", "json"]
    assert main(["montecarlo", *argv]) == 0
    plain = capsys.readouterr().out
    assert main(["monte-carlo", *argv]) == 0
    assert capsys.readouterr().out == plain
    k = len(ta.load_demands("paper-table1").names)
    assert [r["allocator"] for r in json.loads(plain)] == ["pinv"] * k + ["lp"] * k
    assert main(["monte-carlo", "--sigma", "-1"]) == 2
    assert "--sigma" in capsys.readouterr().err


def test_help_names_both_spellings_of_the_command(capsys):
    with pytest.raises(SystemExit, match=r"^0$"):
        main(["--help"])
    assert "montecarlo (monte-carlo)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match=r"^0$"):
        main(["monte-carlo", "--help"])
    assert "also named monte-carlo" in " ".join(capsys.readouterr().out.split())


def test_thrustalloc_monte_carlo_stays_the_function():
    import importlib

    from thrustalloc.execution_errors import sampling, study, table2

    package = importlib.import_module("thrustalloc.execution_errors")
    assert ta.monte_carlo is study.monte_carlo is package.monte_carlo
    assert ta.subset_study is table2.subset_study
    assert sampling.SAMPLE_BATCH > 0

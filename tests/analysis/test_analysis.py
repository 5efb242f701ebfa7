import json
import warnings
from itertools import combinations

import numpy as np
import pytest
from conftest import random_layout
from scipy.optimize import linprog

import thrustalloc as ta
from thrustalloc import analysis
from thrustalloc.cli import main
from thrustalloc.controllability import controllability_table
from thrustalloc.diagnostics import iter_subsets
from thrustalloc.spanning import positive_span_lp, subset_positive_span
from thrustalloc.subset_search import (
    controllable_cdop_groups,
    smallest_cdop_controllable_subset,
)


# ----------------------------------------------------------------- independent references
def lp_positive_span(D: np.ndarray) -> bool:
    """Rank 6 and a strictly positive null vector (x >= 1), by scipy's linprog."""
    if np.linalg.matrix_rank(D) < 6:
        return False
    k = D.shape[1]
    res = linprog(np.zeros(k), A_eq=D, b_eq=np.zeros(6), bounds=[(1, None)] * k, method="highs")
    return res.status == 0


def lp_support(config: ta.ThrusterConfig, u: np.ndarray) -> float:
    """max u^T D F over the thrust box, by linprog."""
    res = linprog(
        -(u @ config.D),
        bounds=list(zip(config.f_min, config.f_max)),
        method="highs",
    )
    assert res.status == 0
    return -res.fun


def lp_ray(config: ta.ThrusterConfig, w: np.ndarray) -> float | None:
    """Largest t >= 0 with t*w attainable (variables F, t), by linprog."""
    n = config.n
    a_eq = np.hstack([config.D, -w[:, None]])
    res = linprog(
        np.r_[np.zeros(n), -1.0],
        A_eq=a_eq,
        b_eq=np.zeros(6),
        bounds=[*zip(config.f_min, config.f_max), (0, None)],
        method="highs",
    )
    return None if res.status != 0 else -res.fun


def layout_with_fmin(rng: np.random.Generator, n: int) -> ta.ThrusterConfig:
    cfg = random_layout(rng, n)
    f_min = rng.uniform(0.0, 0.3, size=n)
    return ta.ThrusterConfig(
        names=cfg.names,
        positions=cfg.positions,
        directions=cfg.directions,
        f_min=f_min,
        f_max=f_min + rng.uniform(0.2, 1.0, size=n),
    )


# ----------------------------------------------------------------- positive span
def test_fast_positive_span_matches_linprog_on_random_subsets_of_paper16(paper16):
    rng = np.random.default_rng(3)
    seen = set()
    for size in (7, 8, 9, 10, 12, 14):
        subsets = np.concatenate(list(iter_subsets(16, size)))
        rows = subsets[rng.choice(len(subsets), 60, replace=False)]
        fast = subset_positive_span(paper16, rows)
        for s, f in zip(rows, fast):
            assert f == lp_positive_span(paper16.D[:, s]), s
            seen.add(bool(f))
    assert seen == {True, False}  # both answers were exercised


def test_fast_positive_span_matches_linprog_on_random_layouts():
    rng = np.random.default_rng(11)
    seen = []
    for _ in range(5):
        cfg = random_layout(rng, 10)
        for size in (7, 8, 10):
            rows = next(iter_subsets(10, size))
            fast = subset_positive_span(cfg, rows)
            ref = [lp_positive_span(cfg.D[:, s]) for s in rows]
            np.testing.assert_array_equal(fast, ref)
            seen.extend(ref)
    assert 0 < sum(seen) < len(seen)


def test_highs_backend_lp_agrees_with_fast_test(paper16):
    rng = np.random.default_rng(5)
    subsets = np.concatenate(list(iter_subsets(16, 9)))
    rows = subsets[rng.choice(len(subsets), 40, replace=False)]
    rows = np.vstack([rows, ta.smallest_cdop_subset(paper16, 9)[None]])
    fast = subset_positive_span(paper16, rows)
    np.testing.assert_array_equal(fast, [positive_span_lp(paper16, s) for s in rows])


def test_full_rank_but_not_positively_spanning_layouts_are_reported(paper16):
    # six thrusters with independent columns: rank 6, but no positive null vector
    six = paper16.subset(ta.smallest_cdop_subset(paper16, 6).tolist())
    assert np.linalg.matrix_rank(six.D) == 6
    assert not ta.positive_span(six)
    # the paper's smallest-CDOP 7-subset: rank 6 and still not positively spanning
    seven = ta.smallest_cdop_subset(paper16, 7)
    assert np.linalg.matrix_rank(paper16.D[:, seven]) == 6
    assert not ta.positive_span(paper16, seven)
    assert not lp_positive_span(paper16.D[:, seven])
    # paper16 without T1 and T2: no thruster left pushes +x without torque about z
    broken = paper16.without(["T1", "T2"])
    assert np.linalg.matrix_rank(broken.D) == 6
    report = ta.check_layout(broken)
    assert report.rank == 6 and report.positive_span is False
    assert report.ball.radius == 0.0
    assert next(a for a in report.axes if a.axis == "+Fx").pure == pytest.approx(0.0, abs=1e-12)


def test_paper16_needs_at_least_eight_thrusters(paper16):
    # the layout decouples into (Tz, Fx, Fy) and (Tx, Ty, Fz) blocks of 8 thrusters each;
    # each block must positively span R^3, which takes 4 vectors: no 7-subset can
    assert controllable_cdop_groups(paper16, [7]) == []
    with pytest.raises(ta.ConfigError, match="positively span"):
        smallest_cdop_controllable_subset(paper16, 7)
    best = smallest_cdop_controllable_subset(paper16, 8)
    assert lp_positive_span(paper16.D[:, best])


def test_smallest_controllable_subset_matches_brute_force():
    rng = np.random.default_rng(8)
    cfg = random_layout(rng, 10)
    for size in (8, 9):
        brute = [
            (ta.cdop(cfg, list(c)), c)
            for c in combinations(range(10), size)
            if lp_positive_span(cfg.D[:, list(c)])
        ]
        if not brute:
            continue
        best = smallest_cdop_controllable_subset(cfg, size)
        assert ta.cdop(cfg, best) == pytest.approx(min(brute)[0], rel=1e-12)


def test_controllable_groups_count_the_lp_positive_spanning_subsets():
    rng = np.random.default_rng(21)
    cfg = random_layout(rng, 10)
    sizes = range(7, 11)
    groups = controllable_cdop_groups(cfg, sizes)
    for size in sizes:
        brute = sum(lp_positive_span(cfg.D[:, list(c)]) for c in combinations(range(10), size))
        assert sum(g.subsets for g in groups if g.size == size) == brute


def test_controllability_table_is_consistent(paper16):
    table = controllability_table(paper16, [8, 9])
    assert len(table.masks) == 12870 + 11440
    assert not np.any(table.positive_span & (table.rank < 6))
    row = int(np.flatnonzero(table.positive_span)[0])
    members = table.members(row)
    assert len(members) == table.size[row]
    assert table.cdop[row] == pytest.approx(ta.cdop(paper16, members))
    assert lp_positive_span(paper16.D[:, members])


def test_pinv_warns_when_its_automatic_subset_is_not_positively_spanning(paper16):
    with pytest.warns(UserWarning, match="positively span"):
        ta.allocator("pinv", paper16, subset_size=7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ta.allocator("pinv", paper16, subset_size=16)  # all 16 positively span


# ----------------------------------------------------------------- failures
def test_failure_tolerance_matches_linprog(paper16):
    ft = ta.failure_tolerance(paper16)
    for i, name in enumerate(paper16.names):
        ok = lp_positive_span(np.delete(paper16.D, i, axis=1))
        assert (name in ft.single_tolerated) == ok
        assert (name in ft.single_not_tolerated) == (not ok)
    pairs = set(ft.double_tolerated)
    assert len(pairs) + len(ft.double_not_tolerated) == 120
    for i, j in combinations(range(16), 2):
        ok = lp_positive_span(np.delete(paper16.D, [i, j], axis=1))
        assert ((paper16.names[i], paper16.names[j]) in pairs) == ok


# ----------------------------------------------------------------- attainable set
@pytest.mark.parametrize("with_fmin", [False, True])
def test_support_function_matches_linprog(paper16, with_fmin):
    rng = np.random.default_rng(2)
    cfg = layout_with_fmin(rng, 9) if with_fmin else paper16
    for u in rng.normal(size=(25, 6)):
        assert ta.analysis.support_function(cfg, u) == pytest.approx(lp_support(cfg, u), rel=1e-9)


@pytest.mark.parametrize("with_fmin", [False, True])
def test_axis_extremes_match_linprog(paper16, with_fmin):
    cfg = layout_with_fmin(np.random.default_rng(4), 10) if with_fmin else paper16
    for a in analysis.axis_extremes(cfg):
        k = ta.WRENCH_LABELS.index(a.axis[1:])
        u = np.zeros(6)
        u[k] = 1.0 if a.axis[0] == "+" else -1.0
        assert a.support == pytest.approx(lp_support(cfg, u), rel=1e-9, abs=1e-12)
        # pure: max t with D F = t u (t free), by linprog
        n = cfg.n
        res = linprog(
            np.r_[np.zeros(n), -1.0],
            A_eq=np.hstack([cfg.D, -u[:, None]]),
            b_eq=np.zeros(6),
            bounds=[*zip(cfg.f_min, cfg.f_max), (None, None)],
            method="highs",
        )
        if res.status == 2:
            assert a.pure is None
        else:
            assert a.pure == pytest.approx(-res.fun, rel=1e-7, abs=1e-10)
        assert a.pure is None or a.pure <= a.support + 1e-12


def test_removing_a_thruster_never_enlarges_the_attainable_set(paper16):
    rng = np.random.default_rng(6)
    dirs = rng.normal(size=(400, 6))
    for cfg in (paper16, random_layout(rng, 10)):
        full = ta.analysis.support_function(cfg, dirs)
        r_full = ta.inscribed_ball(cfg).radius
        L = analysis.characteristic_length(cfg)
        for i in range(cfg.n):
            less = cfg.without([i])
            assert np.all(ta.analysis.support_function(less, dirs) <= full + 1e-12)
            assert ta.inscribed_ball(less, length=L).radius <= r_full + 1e-12


def test_inscribed_ball_against_rays_by_linprog(paper16):
    rng = np.random.default_rng(9)
    for cfg in (paper16, layout_with_fmin(rng, 12)):
        ball = ta.inscribed_ball(cfg)
        L = ball.length
        unscale = np.array([L] * 3 + [1.0] * 3)  # scaled [T/L, F] -> wrench [T, F]
        rays = []
        for u in rng.normal(size=(60, 6)):
            u /= np.linalg.norm(u)
            rays.append(lp_ray(cfg, u * unscale))
        finite = [t for t in rays if t is not None]
        if ball.radius > 0:
            assert len(finite) == len(rays)
            assert min(finite) >= ball.radius * (1 - 1e-9)
            # along the closest facet's normal the boundary is exactly at the radius
            normal = np.array(ball.normal)
            assert lp_ray(cfg, normal * unscale) == pytest.approx(ball.radius, rel=1e-7)
        else:
            assert not ta.positive_span(cfg) or cfg.f_min.max() > 0


def test_ball_radius_is_positive_exactly_when_the_layout_positively_spans():
    rng = np.random.default_rng(12)
    seen = set()
    for _ in range(12):
        cfg = random_layout(rng, 8)
        ps = ta.positive_span(cfg)
        seen.add(ps)
        assert (ta.inscribed_ball(cfg).radius > 1e-12) == ps
    assert seen == {True, False}


def test_ball_about_centre_is_the_smallest_slab_half_width(paper16):
    rng = np.random.default_rng(13)
    cfg = layout_with_fmin(rng, 10)
    ball = ta.inscribed_ball(cfg, length=0.5)
    centre = cfg.D @ (0.5 * (cfg.f_min + cfg.f_max))
    unscale = np.array([0.5] * 3 + [1.0] * 3)
    for u in rng.normal(size=(40, 6)):
        u /= np.linalg.norm(u)
        # largest t with centre + t*u attainable: shift the box to centre it
        half = ta.ThrusterConfig(
            names=cfg.names,
            positions=cfg.positions,
            directions=cfg.directions,
            f_min=0.0,
            f_max=cfg.f_max - cfg.f_min,
        )
        # centre + t w = D F  <=>  t w = D (F - f_min) - (centre - D f_min)
        n = cfg.n
        res = linprog(
            np.r_[np.zeros(n), -1.0],
            A_eq=np.hstack([half.D, -(u * unscale)[:, None]]),
            b_eq=centre - cfg.D @ cfg.f_min,
            bounds=[*zip(half.f_min, half.f_max), (0, None)],
            method="highs",
        )
        assert -res.fun >= ball.radius_about_centre * (1 - 1e-9)


def test_characteristic_length_and_bad_length(paper16):
    assert analysis.characteristic_length(paper16) == pytest.approx(np.sqrt(0.1))
    with pytest.raises(ta.OptionError, match="length"):
        ta.inscribed_ball(paper16, length=-1.0)


# ----------------------------------------------------------------- centre of mass sweep
def test_com_sweep_matches_direct_computation(paper16):
    offsets = [-0.5, -0.1, 0.0, 0.3]
    sweep = ta.com_sweep(paper16, "x", offsets, length=0.3)
    for p, off in zip(sweep, offsets):
        moved = paper16.with_com([off, 0.0, 0.0])
        assert p.cdop == pytest.approx(ta.cdop(moved))
        assert p.positive_span == lp_positive_span(moved.D)
        assert p.ball_radius == pytest.approx(ta.inscribed_ball(moved, length=0.3).radius)
        assert p.support[0] == pytest.approx(lp_support(moved, np.eye(6)[0]))
    assert sweep[2].ball_radius == pytest.approx(ta.inscribed_ball(paper16, length=0.3).radius)
    with pytest.raises(ta.OptionError, match="axis"):
        ta.com_sweep(paper16, "w", [0.0])


def test_com_shift_is_a_linear_map_of_the_attainable_set():
    # about a new centre c the torque is T - c x F: positive span and rank cannot change,
    # the attainable set is the image of the old one, CDOP and the ball change
    rng = np.random.default_rng(14)
    dirs = rng.normal(size=(50, 6))
    for cfg in (random_layout(rng, 12), random_layout(rng, 9)):
        shift = np.array([0.0, 0.7, 0.0])
        moved = cfg.with_com(shift)
        (p,) = ta.com_sweep(cfg, "y", [0.7])
        assert p.positive_span == ta.positive_span(cfg) == lp_positive_span(moved.D)
        cx = np.array(
            [[0, -shift[2], shift[1]], [shift[2], 0, -shift[0]], [-shift[1], shift[0], 0]]
        )
        T = np.block([[np.eye(3), -cx], [np.zeros((3, 3)), np.eye(3)]])
        np.testing.assert_allclose(moved.D, T @ cfg.D, atol=1e-14)
        np.testing.assert_allclose(
            ta.analysis.support_function(moved, dirs),
            ta.analysis.support_function(cfg, dirs @ T),
            rtol=1e-12,
        )
        assert p.cdop == pytest.approx(ta.cdop(moved))
        assert p.cdop != pytest.approx(ta.cdop(cfg))


# ----------------------------------------------------------------- CLI
CHECK_KEYS = {
    "config",
    "thrusters",
    "rank",
    "positive_span",
    "cdop",
    "pinv_frobenius",
    "single_failures_tolerated",
    "single_failures_not_tolerated",
    "double_failures_tolerated",
    "double_failures_not_tolerated",
    "axis_extremes",
    "inscribed_ball",
    "single_failure_ball_radius",
}


def test_cli_check_json_has_the_documented_keys(capsys, paper16):
    assert main(["check", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == CHECK_KEYS
    assert out["rank"] == 6 and out["positive_span"] is True
    assert out["single_failures_tolerated"] == list(paper16.names)
    assert all(len(p) == 2 for p in out["double_failures_tolerated"])
    assert out["cdop"] == pytest.approx(ta.cdop(paper16))
    assert out["pinv_frobenius"] == pytest.approx(np.linalg.norm(np.linalg.pinv(paper16.D)))
    assert [a["axis"] for a in out["axis_extremes"]] == list(analysis.AXES)
    assert set(out["inscribed_ball"]) >= {"radius", "length", "torque_radius", "centre"}


def test_cli_check_json_stdout_is_pure_json_in_a_fresh_process():
    # nothing else may reach standard output, not even a solver's banner printed from C
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "thrustalloc", "check", "--format", "json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert set(json.loads(proc.stdout)) == CHECK_KEYS


def test_cli_check_com_sweep_and_table(capsys):
    assert main(["check", "--com-sweep", "z", "--com-offsets=-0.1,0,0.1", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [p["offset"] for p in out["com_sweep"]] == [-0.1, 0.0, 0.1]
    assert main(["check"]) == 0
    text = capsys.readouterr().out
    assert "positively spans R^6" in text and "inscribed wrench ball" in text


def test_cli_cdop_controllable(capsys, paper16):
    assert main(["cdop", "--controllable", "--sizes", "8", "--format", "json"]) == 0
    (size,) = json.loads(capsys.readouterr().out)["sizes"]
    spanning = int(subset_positive_span(paper16, np.concatenate(list(iter_subsets(16, 8)))).sum())
    assert size["spanning"] == size["count"] == spanning
    assert sum(g["subsets"] for g in size["groups"]) == spanning


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["check", "no-such-layout"], "no-such-layout"),
        (["check", "--length", "abc"], "--length"),
        (["check", "--length", "-2"], "--length"),
        (["check", "--length", "nan"], "--length"),
        (["check", "--com-sweep", "x", "--com-offsets=0:1"], "--com-offsets"),
        (["check", "--com-sweep", "x", "--com-offsets=0:1:zero"], "COUNT"),
        (["check", "--com-sweep", "x", "--com-offsets=a,b"], "--com-offsets"),
        (["cdop", "--controllable", "--sizes", "7-x"], "--sizes"),
        (["cdop", "--controllable", "--sizes", "40"], "--sizes"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_cli_check_rejects_bad_format(capsys):
    with pytest.raises(SystemExit, match=r"^2$") as exc:  # argparse's usage error
        main(["check", "--format", "xml"])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# ----------------------------------------------------------------- shape of the stack
#: The CDOP and analysis stack and the faces that call it.
STACK = (
    "subsets",
    "diagnostics",
    "spanning",
    "facets",
    "full_rank",
    "grouping",
    "sweeps",
    "subset_search",
    "controllability",
    "study_groups",
    "analysis",
    "monte_carlo",
    "cli.cdop",
    "cli.check",
    "cli.montecarlo",
    "plots.montecarlo",
)


def _package_imports() -> dict[str, list[tuple[str, str]]]:
    """Every thrustalloc module and the (module, name) pairs it imports, in functions too."""
    import ast
    from pathlib import Path

    import thrustalloc.solvers

    # the solvers folder installs as thrustalloc.solvers (beside the package when editable)
    roots = [
        (ta.__file__, ["thrustalloc"]),
        (thrustalloc.solvers.__file__, ["thrustalloc", "solvers"]),
    ]
    modules = {}
    for init, prefix in roots:
        root = Path(init).resolve().parent
        for path in root.rglob("*.py"):
            parts = [*prefix, *path.relative_to(root).with_suffix("").parts]
            if parts[:2] == ["thrustalloc", "solvers"] and prefix == ["thrustalloc"]:
                continue  # read from the solvers root
            package = parts[-1] == "__init__"
            name = ".".join(parts[:-1] if package else parts)
            here = name if package else name.rpartition(".")[0]
            found = []
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom):
                    base = node.module or ""
                    if node.level:
                        up = here.split(".")[: len(here.split(".")) - node.level + 1]
                        base = ".".join([*up, *([base] if base else [])])
                    found += [(base, a.name) for a in node.names]
                elif isinstance(node, ast.Import):
                    found += [(a.name, "") for a in node.names]
            modules[name] = found
    return modules


def _in_stack(module: str) -> bool:
    return any(
        module == f"thrustalloc.{s}" or module.startswith(f"thrustalloc.{s}.") for s in STACK
    )


def test_analysis_stack_reads_no_private_name_of_another_module():
    modules = _package_imports()
    private = [
        f"{m} imports {name} from {source}"
        for m, found in modules.items()
        if _in_stack(m)
        for source, name in found
        if source.startswith("thrustalloc") and name.startswith("_") and not name.startswith("__")
    ]
    assert private == []


def test_analysis_stack_has_no_import_circle():
    modules = _package_imports()

    def target(source: str, name: str) -> str | None:
        if f"{source}.{name}" in modules:
            return f"{source}.{name}"
        while source and source not in modules:
            source = source.rpartition(".")[0]
        return source or None

    graph = {
        m: {t for s, n in found if (t := target(s, n)) and t != m} for m, found in modules.items()
    }
    # every module the stack reaches, and whether any of them reaches back
    for start in [m for m in graph if _in_stack(m)]:
        seen, todo = set(), list(graph[start])
        while todo:
            m = todo.pop()
            if m not in seen:
                seen.add(m)
                todo += graph[m]
        assert start not in seen, f"{start} imports itself through {sorted(seen)}"

"""The paper's question in closed loop: smaller active-set CDOP, smaller errors?

Seeded campaigns of ``thrustalloc.sim.cdop_study.hold_scenario`` (holding an attitude
and a position in orbit for 300 s, CW and gravity gradient, PID with feed-forward, the
paper's additive execution error on every firing) flown with lp, qp, nullspace, pinv and
pinv on the smallest-CDOP subset of 7 thrusters, RUNS runs each, at two error sizes:
sigma = 1 % and 0.1 % of f_max. Each run records its mean active-set CDOP and its final
and RMS pointing and position errors. The statistics (slope of error on CDOP with a
stratified bootstrap 95 % interval, Spearman's rank correlation and its p-value,
per-allocator means with intervals) are of the allocators whose answers the thrusters
can execute (no answer out of limits: lp, qp, nullspace); pinv's answers are out of
limits at every step, and what it leaves without any execution error is in the
baseline. Writes ``cdop_closed_loop.csv`` (the runs) and ``cdop_closed_loop.json`` (the
statistics, the baselines, the torque and force parts of each allocator's CDOP from its
run 0) to --out, the figure (RMS and final pointing error and fuel against CDOP) to
--figure, and with --page the study's tables into that page, between its markers.
--redraw computes the statistics, the figure and the page's tables again from the
runs in --out, flying nothing.

    python benchmarks/cdop_closed_loop.py [--runs 64] [--seed 0] [--scheduler local:2]
        [--out docs/guide/data] [--figure docs/guide/cdop-closed-loop.png]
        [--page docs/guide/cdop-closed-loop.md]
    python benchmarks/cdop_closed_loop.py --redraw [--page docs/guide/cdop-closed-loop.md]
    python benchmarks/cdop_closed_loop.py --tables FILE.json   # the docs page's tables
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pages import write_between

ROOT = Path(__file__).resolve().parents[1]

#: Error sizes, N: 1 % and 0.1 % of the 0.04 N thrusters' f_max.
SIGMAS = (4e-4, 4e-5)

#: What the figure plots against CDOP, one panel each.
FIGURE_METRICS = ("rms_attitude_error_deg", "final_attitude_error_deg", "fuel_Ns")

#: The quantities of the page's tables, with their headings.
TABLE_METRICS = {
    "rms_attitude_error_deg": "RMS pointing (°)",
    "final_attitude_error_deg": "final pointing (°)",
    "rms_position_error_m": "RMS position (m)",
    "final_position_error_m": "final position (m)",
    "fuel_Ns": "fuel (N·s)",
}

#: The markers between which --page writes the tables.
MARK_BEGIN = "<!-- study tables: benchmarks/cdop_closed_loop.py --page -->"
MARK_END = "<!-- end of the study tables -->"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=64, help="runs per allocator (default 64)")
    ap.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    ap.add_argument("--duration", type=float, default=300.0, help="s (default 300)")
    ap.add_argument("--scheduler", default=None, help="local, local:N or tcp://host:port")
    ap.add_argument("--chunk-size", type=int, default=4)
    ap.add_argument("--boot", type=int, default=2000, help="bootstrap resamples")
    ap.add_argument("--out", default=str(ROOT / "docs" / "guide" / "data"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "guide" / "cdop-closed-loop.png"))
    ap.add_argument("--page", help="a Markdown page whose tables (between markers) to rewrite")
    ap.add_argument(
        "--redraw", action="store_true", help="statistics, figure, page from --out's runs"
    )
    ap.add_argument("--tables", metavar="JSON", help="print the Markdown tables of a study")
    args = ap.parse_args(argv)
    if args.tables:
        print(markdown(json.loads(Path(args.tables).read_text(encoding="utf-8"))))
        return 0
    if args.redraw:
        from thrustalloc.sim.cdop_study import read_rows, write_study

        out = Path(args.out)
        summary = json.loads((out / "cdop_closed_loop.json").read_text(encoding="utf-8"))
        rows = read_rows(out / "cdop_closed_loop.csv")
        boot = next(iter(summary["statistics"].values()))["all"]["n_boot"]
        summary["statistics"] = statistics(rows, summary["executing"], boot, summary["seed"])
        write_study(rows, summary, out)
        publish(rows, summary, args.figure, args.page)
        return 0

    import thrustalloc as ta
    from thrustalloc.sim import run
    from thrustalloc.sim.cdop_study import (
        METRICS,
        active_set_parts,
        baseline_errors,
        cdop_campaign,
        hold_scenario,
        study_allocators,
        write_study,
    )
    from thrustalloc.sim.dispersions import dispersed_scenario

    base = hold_scenario(duration=args.duration)
    variants = study_allocators(base.layout)
    t0 = time.perf_counter()
    rows = []
    for sigma in SIGMAS:
        rows += cdop_campaign(
            hold_scenario(sigma=sigma, duration=args.duration),
            variants,
            runs=args.runs,
            seed=args.seed,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
        )
    campaign_s = time.perf_counter() - t0
    baseline = baseline_errors(base, variants)
    executing = [lb for lb, b in baseline.items() if b["out_of_limits_steps"] == 0]
    parts: dict[str, dict[str, dict[str, float]]] = {}
    for sigma in SIGMAS:
        first, _ = dispersed_scenario(hold_scenario(sigma, args.duration), base.dispersions,
                                      args.seed, 0)  # fmt: skip
        mine = [r for r in rows if r["sigma_N"] == sigma]
        parts[f"{sigma:g}"] = {}
        for label, name, opts in variants:  # run 0 again, with its record
            result = run(first, ta.allocator(name, base.layout, **opts))
            parts[f"{sigma:g}"][label] = active_set_parts(result, base.layout)
            logged = next(r["mean_cdop"] for r in mine if r["allocator"] == label)
            assert abs(result.mean_cdop - logged) <= 1e-12 * logged, (sigma, label)
    summary = {
        "scenario": {
            "name": base.name,
            "duration_s": base.duration,
            "control_period_s": base.control_period,
            "dynamics_step_s": base.dynamics_step,
            "orbit_radius_m": base.orbit.radius,
            "integral_rates_rad_s": [base.integral.attitude_rate, base.integral.position_rate],
            "feedforward": base.feedforward,
        },
        "sigmas_N": list(SIGMAS),
        "allocators": [{"label": lb, "allocator": n, "options": o} for lb, n, o in variants],
        "executing": executing,
        "runs_per_allocator": args.runs,
        "seed": args.seed,
        "baseline": baseline,
        "statistics": statistics(rows, executing, args.boot, args.seed),
        "parts_of_run_0": parts,
        "campaign_s": campaign_s,
        "scheduler": args.scheduler or "in-process",
        "command": "python benchmarks/cdop_closed_loop.py " + " ".join(sys.argv[1:]),
    }
    csv_path, json_path = write_study(rows, summary, args.out)
    publish(rows, summary, args.figure, args.page)
    report(summary, METRICS)
    print(f"wrote {csv_path}, {json_path}, {args.figure}")
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"load average: {load} on {os.cpu_count()} cores")
    return 0


def report(summary: dict, metrics: tuple[str, ...]) -> None:
    """The study's numbers, for people."""
    print(f"{summary['scenario']['name']}: {summary['runs_per_allocator']} runs per allocator "
          f"and error size, seed {summary['seed']}; campaigns {summary['campaign_s']:.0f} s "
          f"({summary['scheduler']})")  # fmt: skip
    print("baseline (no execution errors): " + "; ".join(
        f"{lb} {b['rms_attitude_error_deg']:.2g}° {b['rms_position_error_m']:.2g} m"
        f"{' (out of limits)' if b['out_of_limits_steps'] else ''}"
        for lb, b in summary["baseline"].items()))  # fmt: skip
    for sigma, groups in summary["statistics"].items():
        everyone = groups["all"]
        print(f"\nsigma {sigma} N")
        head = f"{'allocator':10} {'CDOP':>6} {'torque':>6} {'force':>6} {'firing':>6}"
        head += f" {'bias µN·m':>9} {'spread':>7}"
        print(head + "".join(f" {m.replace('_error', ''):>26}" for m in metrics))
        for label, p in summary["parts_of_run_0"][sigma].items():
            line = (
                f"{label:10} {everyone[metrics[0]]['by_allocator'][label]['mean_cdop']:6.3f} "
                f"{p['torque_part']:6.3f} {p['force_part']:6.3f} {p['firing_cdop']:6.3f} "
                f"{p['torque_bias'] * 1e6:9.3g} {p['torque_spread'] * 1e6:7.3g}"
            )
            for m in metrics:
                g = everyone[m]["by_allocator"][label]
                line += f" {g['mean']:9.3g} [{g['mean_ci95'][0]:.3g}, {g['mean_ci95'][1]:.3g}]"
            print(line)
        s_ex = groups["executing"]
        print(f"over {', '.join(summary['executing'])} ({s_ex['runs']} runs):")
        for m in metrics:
            s = s_ex[m]
            print(f"  {m:26} slope {s['slope']:+.3g} [{s['slope_ci95'][0]:+.3g}, "
                  f"{s['slope_ci95'][1]:+.3g}] per unit CDOP; Spearman rho "
                  f"{_correlation(s, 'spearman_rho')} (p = {s['spearman_p']:.2g}); Pearson r "
                  f"{_correlation(s, 'pearson_r')}; allocators' means "
                  f"rho {s['allocator_spearman_rho']:+.2f}: {s['error_with_cdop']}")  # fmt: skip
    print("\nCDOP, torque, force: mean active-set CDOP and its torque and force parts; firing:")
    print("CDOP of the thrusters that fired; bias, spread: of the torque error (run 0);")
    print("errors: mean [95 % interval]")


def statistics(rows: list[dict], executing: list[str], boot: int, seed: int) -> dict:
    """Per error size: the statistics of the runs of ``executing``, and of every run."""
    from thrustalloc.sim.cdop_study import cdop_statistics

    out = {}
    for sigma in dict.fromkeys(r["sigma_N"] for r in rows):
        mine = [r for r in rows if r["sigma_N"] == sigma]
        used = [r for r in mine if r["allocator"] in executing]
        out[f"{sigma:g}"] = {
            "executing": cdop_statistics(used, n_boot=boot, seed=seed),
            "all": cdop_statistics(mine, n_boot=boot, seed=seed),
        }
    return out


def publish(rows: list[dict], summary: dict, figure: str, page: str | None) -> None:
    """Draw the figure of the runs and, when ``page`` is given, write its tables into it."""
    from thrustalloc.plots import save_figure
    from thrustalloc.sim.plots import plot_cdop_errors

    fig = plot_cdop_errors(rows, summary["executing"], FIGURE_METRICS, log=FIGURE_METRICS[:2])
    save_figure(fig, figure)
    print(f"wrote {figure}")
    if page:
        path = Path(page)
        write_between(path, MARK_BEGIN, MARK_END, markdown(summary))
        print(f"wrote the tables of {path}")


def _mean(g: dict) -> str:
    """A mean with its 95 % interval."""
    return f"{g['mean']:.3g} [{g['mean_ci95'][0]:.3g}, {g['mean_ci95'][1]:.3g}]"


def _correlation(s: dict, key: str) -> str:
    """A correlation with its 95 % interval."""
    lo, hi = s[{"pearson_r": "pearson_ci95", "spearman_rho": "spearman_ci95"}[key]]
    return f"{s[key]:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def markdown(summary: dict) -> str:
    """Per error size: a table of the allocators, and the statistics over those in the fit."""
    out = []
    for sigma, groups in summary["statistics"].items():
        ex, every = groups["executing"], groups["all"]
        parts = summary["parts_of_run_0"][sigma]
        out += [
            f"**σ = {sigma} N**, {summary['runs_per_allocator']} runs per allocator:",
            "",
            "| allocator | mean CDOP | torque part (m) | force part | torque error bias, "
            "spread (µN·m) | " + " | ".join(TABLE_METRICS.values()) + " |",
            "| --- " * (5 + len(TABLE_METRICS)) + "|",
        ]
        for label, p in parts.items():
            src = ex if label in summary["executing"] else every
            cells = [_mean(src[m]["by_allocator"][label]) for m in TABLE_METRICS]
            cdop = src["rms_attitude_error_deg"]["by_allocator"][label]["mean_cdop"]
            out.append(
                f"| {label} | {cdop:.3f} | {p['torque_part']:.3f} | {p['force_part']:.3f} | "
                f"{p['torque_bias'] * 1e6:.3g}, {p['torque_spread'] * 1e6:.3g} | "
                + " | ".join(cells)
                + " |"
            )
        out += [
            "",
            f"Over {', '.join(summary['executing'])} ({ex['runs']} runs):",
            "",
            "| quantity | slope per unit CDOP [95 %] | Pearson r [95 %] | Spearman ρ [95 %] "
            "(p) | r within an allocator | ρ of the allocators' means (p) | with CDOP |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for m, heading in TABLE_METRICS.items():
            s = ex[m]
            within = "n/a" if s["within_pearson_r"] is None else f"{s['within_pearson_r']:+.2f}"
            out.append(
                f"| {heading} | {s['slope']:+.3g} [{s['slope_ci95'][0]:+.3g}, "
                f"{s['slope_ci95'][1]:+.3g}] | {_correlation(s, 'pearson_r')} | "
                f"{_correlation(s, 'spearman_rho')} (p = {s['spearman_p']:.2g}) | {within} "
                f"| {s['allocator_spearman_rho']:+.2f} (p = {s['allocator_spearman_p']:.2g}) "
                f"| {s['error_with_cdop']} |"
            )
        out.append("")
    return "\n".join(out).rstrip("\n")


if __name__ == "__main__":
    sys.exit(main())

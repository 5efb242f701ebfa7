"""``thrustalloc montecarlo``: allocation error under random execution error (paper, section 3)."""

from __future__ import annotations

import argparse
import math
import sys
import textwrap

from thrustalloc._input import short
from thrustalloc.cli._args import check_table_and_figure, parse_allocators
from thrustalloc.cli._format import FORMATS, emit, to_csv, to_json, to_table
from thrustalloc.cli.cdop import explain_empty, parse_sizes
from thrustalloc.cli.check import parse_number
from thrustalloc.errors import OptionError
from thrustalloc.execution_errors import ERROR_MODELS, monte_carlo, subset_study
from thrustalloc.files import load_config, load_demands

__all__ = ["add_parser", "run"]

_ALLOCATOR_COLUMNS = [
    ("allocator", "allocator", None),
    ("demand", "demand", None),
    ("status", "status", None),
    ("active", "active", None),
    ("cdop", "CDOP", ".4f"),
    ("rms_error", "RMS |E|", ".5g"),
    ("predicted_rms", "predicted", ".5g"),
    ("rms_se", "std err", ".2g"),
]

_SUBSET_COLUMNS = [
    ("size", "thrusters", None),
    ("cdop", "CDOP", ".4f"),
    ("subsets", "subsets", None),
    ("controllable", "pos. span", None),
    ("sampled", "sampled", None),
    ("out_of_limits", "off-limit", None),
    ("demand", "demand", None),
    ("rms_error", "RMS |E|", ".5g"),
    ("predicted_rms", "predicted", ".5g"),
    ("rms_se", "std err", ".2g"),
]


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``montecarlo`` subcommand (also named ``monte-carlo``)."""
    p = sub.add_parser(
        "montecarlo",
        aliases=["monte-carlo"],
        help="RMS allocation error under random thrust errors, against CDOP (Figure 1)",
        description=(
            "Allocate each demand with each allocator, add random thrust execution errors "
            "and report the RMS wrench error beside its analytic value and the CDOP of "
            "the thrusters taking part. With --subsets: the pseudo-inverse over thruster "
            "subsets grouped by CDOP (the paper's Table 2). The command is also named "
            "monte-carlo (as the Python function thrustalloc.execution_errors)."
        ),
    )
    p.add_argument(
        "config", nargs="?", default="paper16", help="built-in layout name or layout file"
    )
    p.add_argument("--demands", default="paper-table1", help="demand file or built-in name")
    p.add_argument(
        "--allocators",
        help="comma-separated allocator names (default: all registered)",
    )
    p.add_argument("--error", choices=ERROR_MODELS, default="additive", help="error model")
    p.add_argument(
        "--sigma",
        help="additive error std, N (default 0.001), or proportional error std, relative "
        "(default 0.01)",
    )
    p.add_argument("--angle", help="direction error angle, degrees (default 0.5)")
    p.add_argument("--samples", default="10000", help="samples per run (default 10000)")
    p.add_argument("--seed", default="0", help="random seed (default 0)")
    p.add_argument(
        "--subsets",
        metavar="SIZES",
        help="Table 2 study: pinv over rank-6 subsets of these sizes, e.g. 7-9",
    )
    p.add_argument(
        "--per-group", default="20", help="subsets simulated per CDOP group (default 20)"
    )
    p.add_argument("--plot", metavar="FILE", help="also save Figure 1 (error against CDOP)")
    p.add_argument("--format", choices=FORMATS, default="table", help="output format")
    p.add_argument("--output", help="write to this file instead of standard output")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress line on stderr (default: when stderr is a terminal)",
    )
    p.set_defaults(run=run)


def _int(text: str, what: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise OptionError(f"{what} {short(text)}: expected an integer") from None
    if value < low:
        raise OptionError(f"{what} {short(text)}: must be >= {low}")
    return value


def _model(args: argparse.Namespace) -> dict[str, float | None]:
    if args.error == "direction":
        if args.sigma is not None:
            raise OptionError("--sigma: not used by --error direction; give --angle (degrees)")
        deg = 0.5 if args.angle is None else parse_number(args.angle, "--angle")
        if deg < 0:
            raise OptionError(f"--angle {short(args.angle)}: must be >= 0 degrees")
        return {"sigma": None, "angle": math.radians(deg)}
    if args.angle is not None:
        raise OptionError(f"--angle: only for --error direction, not {args.error}")
    default = 1e-3 if args.error == "additive" else 1e-2
    sigma = default if args.sigma is None else parse_number(args.sigma, "--sigma")
    if sigma < 0:
        raise OptionError(f"--sigma {short(args.sigma)}: must be >= 0")
    return {"sigma": sigma, "angle": None}


def describe_model(error: str, sigma: float | None, angle: float | None) -> str:
    """One line stating the execution-error model and its size, for the table's head."""
    if error == "additive":
        return f"error model: additive, dF_i ~ N(0, σ²) on the active thrusters, σ = {sigma:g} N"
    if error == "proportional":
        return f"error model: proportional, dF_i = F_i ε_i, ε_i ~ N(0, σ²), σ = {sigma:g}"
    deg = math.degrees(angle or 0.0)
    return (
        f"error model: direction, each thrust direction tilted by {deg:g} degrees "
        "towards a uniformly random azimuth"
    )


def _heading(
    args: argparse.Namespace,
    model: dict[str, float | None],
    samples: int,
    seed: int,
    allocators: list[str],
) -> str:
    what = (
        "pinv on sampled subsets, per CDOP group"
        if args.subsets is not None
        else "allocators " + ", ".join(allocators)
    )
    parts = [
        f"{args.config}, demands {args.demands}: {what}",
        describe_model(args.error, model["sigma"], model["angle"]),
        f"{samples} samples per run, seed {seed}; RMS |E| = RMS of |C - D (F + dF)| "
        "(N·m and N in one norm), predicted = its analytic value, std err = standard "
        "error of RMS |E|",
    ]
    lines = [ln for p in parts for ln in textwrap.wrap(p, 80, subsequent_indent="  ")]
    return "\n".join([*lines, "", ""])


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc montecarlo``."""
    check_table_and_figure(args.output, args.plot, inputs=[args.config, args.demands])
    names = parse_allocators(args.allocators)
    config = load_config(args.config)
    demands = load_demands(args.demands)
    model = _model(args)
    samples = _int(args.samples, "--samples", 2)
    seed = _int(args.seed, "--seed", 0)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    if args.subsets is not None:
        if args.allocators is not None:
            raise OptionError("--allocators: the --subsets study uses pinv only; drop one")
        try:
            sizes = parse_sizes(args.subsets, config.n)
        except OptionError as exc:  # same syntax as cdop --sizes, named after this flag
            raise OptionError(str(exc).replace("--sizes", "--subsets", 1)) from None
        per_group = _int(args.per_group, "--per-group", 1)
        records = subset_study(
            config,
            demands,
            sizes,
            error=args.error,
            samples=samples,
            subsets_per_group=per_group,
            seed=seed,
            progress=progress,
            **model,
        )
        columns = _SUBSET_COLUMNS
    else:
        records = monte_carlo(
            config,
            demands,
            names,
            error=args.error,
            samples=samples,
            seed=seed,
            progress=progress,
            **model,
        )
        columns = _ALLOCATOR_COLUMNS
    rows = [r.to_dict() for r in records]
    have = {r.get("size") for r in rows}
    missing = [] if args.subsets is None else [k for k in sizes if k not in have]
    if args.format == "json":
        text = to_json(rows)
    elif args.format == "csv":
        text = to_csv(rows)
    elif missing and not rows:  # explained, as cdop does, not an empty table
        text = explain_empty(config, missing, False)
    else:
        names = list(dict.fromkeys(getattr(r, "allocator", "pinv") for r in records))
        text = _heading(args, model, samples, seed, names) + to_table(rows, columns)
    if missing and (rows or args.format != "table"):
        note = explain_empty(config, missing, False)
        print(f"thrustalloc montecarlo: note: {note}", file=sys.stderr)
    if args.plot:
        from thrustalloc.plots.allocations import save_figure
        from thrustalloc.plots.montecarlo import plot_execution_error

        save_figure(plot_execution_error(records), args.plot)
    emit(text, args.output)
    return 0

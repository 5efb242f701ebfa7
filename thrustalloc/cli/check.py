"""``thrustalloc check``: controllability, failure tolerance and attainable set of a layout."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from thrustalloc._input import short
from thrustalloc.analysis import CheckReport, check_layout
from thrustalloc.cli._args import check_output_path
from thrustalloc.cli._format import emit, to_table
from thrustalloc.cli.cdop import add_run_options, scheduler_option
from thrustalloc.errors import OptionError
from thrustalloc.facets import FACET_CHUNK
from thrustalloc.files import load_config
from thrustalloc.numeric import number
from thrustalloc.parallel import parse_positive_int

__all__ = ["add_parser", "parse_number", "parse_offsets", "run"]


def parse_number(text: str, what: str, *, positive: bool = False) -> float:
    """Parse a finite number (``positive``: > 0) or raise ``OptionError`` naming the flag."""
    value = number(text, f"{what} {short(text)}", OptionError, text=True)
    if positive and value <= 0:
        raise OptionError(
            f"{what} {short(text)}: expected a finite {'positive ' if positive else ''}number"
        )
    return value


def parse_offsets(text: str) -> list[float]:
    """Parse ``"START:STOP:COUNT"`` (evenly spaced, m) or a comma list of offsets (m)."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise OptionError(f"--com-offsets {short(text)}: expected START:STOP:COUNT or a,b,c")
        lo = parse_number(parts[0], "--com-offsets start")
        hi = parse_number(parts[1], "--com-offsets stop")
        try:
            count = int(parts[2])
        except ValueError:
            count = 0
        if count < 1:
            raise OptionError(f"--com-offsets {short(text)}: COUNT must be an integer >= 1")
        return np.linspace(lo, hi, count).tolist()
    return [parse_number(p, "--com-offsets") for p in text.split(",")]


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``check`` subcommand."""
    p = sub.add_parser(
        "check",
        help="6-DOF controllability, failure tolerance and attainable wrench set of a layout",
        description=(
            "Rank of D; whether the push-only thrusters positively span R^6; which single "
            "and double failures keep that; the largest torque and force along each axis; "
            "the largest wrench ball inside the attainable set; CDOP and ||pinv(D)||_F."
        ),
    )
    p.add_argument(
        "config",
        nargs="?",
        default="paper16",
        help="built-in layout name or layout file (default: paper16)",
    )
    p.add_argument("--format", choices=("table", "json"), default="table", help="output format")
    p.add_argument(
        "--length",
        help="length L (m) scaling torque to force in the inscribed ball "
        "(default: the RMS torque arm of the layout)",
    )
    p.add_argument(
        "--com-sweep",
        choices=("x", "y", "z"),
        help="also move the centre of mass along this body axis",
    )
    p.add_argument(
        "--com-offsets",
        default="-0.1:0.1:11",
        help="offsets of the sweep, m: START:STOP:COUNT or a,b,c (default: -0.1:0.1:11)",
    )
    p.add_argument("--output", help="write to this file instead of standard output")
    add_run_options(p, chunk=False)
    p.add_argument(
        "--chunk-size",
        default=str(FACET_CHUNK),
        help=f"5-thruster sets per chunk of the facet pass (default {FACET_CHUNK})",
    )
    p.set_defaults(run=run)


def _names(items: list[Any]) -> str:
    """Names joined with ``, ``; a failure pair as ``(T1, T2)``.

    Thruster names cannot contain a comma (layouts refuse it), so the list reads back
    unambiguously whatever other characters the names use (``+``, spaces, brackets).
    """
    return (
        ", ".join(item if isinstance(item, str) else f"({', '.join(item)})" for item in items)
        or "-"
    )


def format_table(report: CheckReport, title: str) -> str:
    """Text report for people."""
    d = report.to_dict()
    n = len(report.names)
    ball = report.ball
    single = report.failures
    lines = [
        f"layout {title}: {n} thrusters",
        f"rank of D                      {report.rank}",
        f"positively spans R^6           {'yes' if report.positive_span else 'NO'}"
        + ("" if report.positive_span else " (push-only thrusters cannot control all 6 DOF)"),
        f"CDOP, all thrusters            {report.cdop:.4f}  "
        "(RMS wrench error per N of thrust error)",
        f"||pinv(D)||_F                  {report.pinv_frobenius:.4f}  "
        "(RMS pinv thrust error per unit wrench-demand error)",
        "",
        f"single failures tolerated      {len(single.single_tolerated)} of {n}: "
        f"{_names(single.single_tolerated)}",
        f"single failures NOT tolerated  {_names(single.single_not_tolerated)}",
        f"double failures tolerated      {len(single.double_tolerated)} of {n * (n - 1) // 2}",
        f"double failures NOT tolerated  {_names(d['double_failures_not_tolerated'])}",
        "",
        "attainable wrench set, per signed body axis:",
        "  support = largest component, the other five free; "
        "pure = largest with the other five zero",
    ]
    rows = [
        {"axis": a.axis, "unit": a.unit, "support": a.support, "pure": a.pure} for a in report.axes
    ]
    table = to_table(
        rows,
        [
            ("axis", "axis", None),
            ("support", "support", ".6g"),
            ("pure", "pure", ".6g"),
            ("unit", "unit", None),
        ],
    )
    lines += ["  " + line for line in table.splitlines()]
    lines += [
        "",
        f"inscribed wrench ball (norm of [T/L, F], L = {ball.length:.4g} m, centred at zero):",
        f"  radius {ball.radius:.6g} N: every force up to {ball.radius:.6g} N and every torque "
        f"up to {ball.torque_radius:.6g} N·m is attainable",
        f"  about the zonotope centre D(f_min+f_max)/2: {ball.radius_about_centre:.6g} N",
    ]
    if report.single_failure_ball_radius:
        worst = min(report.single_failure_ball_radius.items(), key=lambda kv: kv[1])
        lines.append(f"  after the worst single failure ({worst[0]}): {worst[1]:.6g} N")
    if report.com_sweep is not None:
        lines += ["", f"centre-of-mass sweep along {report.com_sweep[0].axis}:"]
        rows = [
            {
                "offset": p.offset,
                "positive_span": "yes" if p.positive_span else "NO",
                "rank": p.rank,
                "cdop": p.cdop,
                "ball": p.ball_radius,
            }
            for p in report.com_sweep
        ]
        table = to_table(
            rows,
            [
                ("offset", "offset (m)", ".4g"),
                ("rank", "rank", None),
                ("positive_span", "positive span", None),
                ("cdop", "CDOP", ".4f"),
                ("ball", "ball radius (N)", ".6g"),
            ],
        )
        lines += ["  " + line for line in table.splitlines()]
    return "\n".join(lines)


def _plain(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc check``."""
    check_output_path(args.output, inputs=[args.config])
    config = load_config(args.config)
    length = None if args.length is None else parse_number(args.length, "--length", positive=True)
    offsets = parse_offsets(args.com_offsets) if args.com_sweep else None
    chunk = parse_positive_int(args.chunk_size, "--chunk-size")
    scheduler = scheduler_option(args.scheduler)
    report = check_layout(
        config,
        length=length,
        com_axis=args.com_sweep,
        com_offsets=offsets,
        scheduler=scheduler,
        progress=False if args.quiet else None,
        chunk=chunk,
    )
    if args.format == "json":
        d = report.to_dict()
        d = {"config": str(args.config), **d}
        text = json.dumps(_plain(d), indent=2, ensure_ascii=False)
    else:
        text = format_table(report, str(args.config))
    emit(text, args.output)
    return 0

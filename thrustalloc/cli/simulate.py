"""``thrustalloc simulate``: allocators in a closed loop, one manoeuvre each."""

from __future__ import annotations

import argparse
import math
import textwrap
from collections.abc import Iterable, Sequence
from typing import Any

from thrustalloc.cli._args import check_output_paths, parse_allocators
from thrustalloc.cli._format import FORMATS, emit, to_csv, to_json
from thrustalloc.cli.simulate_campaign import campaign_counts, run_campaign
from thrustalloc.errors import OptionError
from thrustalloc.numeric import number

__all__ = ["RECORD_KEYS", "add_parser", "format_table", "records_for_export", "run"]

#: Keys of each JSON record and the CSV columns, in order.
RECORD_KEYS = (
    "allocator",
    "scenario",
    "fuel_Ns",
    "settling_time_s",
    "final_attitude_error_deg",
    "final_position_error_m",
    "final_rate_deg_s",
    "final_speed_m_s",
    "max_attitude_error_deg",
    "statuses",
    "allocate_time_us_median",
    "allocate_time_us_max",
    "clipped_steps",
    "run_time_s",
    "compile_time_s",
    "mean_cdop",
    "rms_attitude_error_deg",
    "rms_position_error_m",
)

_PULSE_MODES = ("schmitt", "remainder", "plain")


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate",
        help="allocators in a closed loop: fuel, settling time, final errors, statuses",
        description=(
            "Fly one manoeuvre with each allocator: a rigid body under PD attitude and "
            "translation control, the allocator every control period, optional pulse "
            "modulation and thruster failures. Default: paper16 on a 50 kg body, a 90° "
            "slew about z with a 5 m translation along x, 600 s at 10 Hz."
        ),
    )
    p.add_argument(
        "scenario",
        nargs="?",
        help="TOML scenario file (default: the built-in paper16 slew-and-translate)",
    )
    p.add_argument(
        "--allocators",
        help="comma-separated allocator names (default: the scenario's, else every one)",
    )
    p.add_argument(
        "--backend",
        help="solver backend for every allocator that takes one (e.g. highs, daqp)",
    )
    p.add_argument(
        "--pulses",
        choices=_PULSE_MODES,
        help="on/off thrusters through this pulse modulator (overrides the scenario's)",
    )
    p.add_argument(
        "--min-on-time",
        metavar="S",
        help="minimum on-time of the pulse modulator, s (with --pulses)",
    )
    p.add_argument(
        "--runs",
        metavar="N",
        help="a campaign: N dispersed runs per allocator (dispersions from the scenario's "
        "[dispersions] table or the defaults), one record per run plus a summary",
    )
    p.add_argument("--seed", default="0", metavar="S", help="campaign seed (default 0)")
    p.add_argument(
        "--scheduler",
        help="where campaign runs go: none (in-process, default), local, local:N, "
        "or a Dask scheduler address tcp://host:port",
    )
    p.add_argument(
        "--chunk-size",
        default="4",
        metavar="K",
        help="campaign runs per chunk; each chunk builds its allocator once (default 4)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--format", choices=FORMATS, default="table", help="output format")
    p.add_argument("--output", help="write to this file instead of standard output")
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="write errors against time and thrust histories to FILE (.png, .svg, .pdf)",
    )
    p.set_defaults(run=run)


def records_for_export(results: Iterable[Any]) -> list[dict[str, Any]]:
    """Plain records with exactly the keys :data:`RECORD_KEYS`.

    NaN, and the settling time of a run that never settled, are None.
    """
    out = []
    for r in results:
        d = r.summary()
        out.append(
            {
                k: (None if isinstance(d[k], float) and not math.isfinite(d[k]) else d[k])
                for k in RECORD_KEYS
            }
        )
    return out


def _csv_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [
        {
            **r,
            "statuses": " ".join(f"{k}={v}" for k, v in r["statuses"].items()),
        }
        for r in rows
    ]


def _num(v: float | None, fmt: str) -> str:
    return "never" if v is None else format(v, fmt)


def format_table(results: Sequence[Any], scenario: Any) -> str:
    """One row per allocator, for people."""
    from thrustalloc.cli._format import to_table

    sc = scenario
    pulses = "continuous thrust"
    if sc.pulses is not None:
        pulses = "pulsed: " + ", ".join(f"{k}={v}" for k, v in sc.pulses.items())
    head = [
        f"{sc.name}: {sc.layout.n} thrusters, {sc.body.mass:g} kg, {sc.duration:g} s, "
        f"control {1 / sc.control_period:g} Hz, dynamics step {sc.dynamics_step * 1e3:g} ms",
        f"{pulses}; settled = attitude error <= {sc.settling.attitude_deg:g}° and "
        f"position error <= {sc.settling.position_m:g} m to the end",
    ]
    from thrustalloc.sim.assembly import describe_models

    head += describe_models(sc)
    for ev in sc.events:
        what = "off" if ev.kind == "off" else f"stuck at {ev.thrust:g} N"
        head.append(
            f"event: {ev.thruster} {what} at {ev.time:g} s, allocator told at "
            f"{ev.time + ev.delay:g} s"
        )
    rows = []
    for r in results:
        s = r.statuses
        rows.append(
            {
                "allocator": r.allocator,
                "fuel": r.fuel_Ns,
                "settle": _num(r.settling_time_s, ".1f"),  # never settled: "never"
                "att": r.final_attitude_error_deg,
                "pos": r.final_position_error_m,
                "st": f"{s['optimal']}/{s['saturated']}/{s['out_of_limits']}/{s['failed']}",
                "t": r.allocate_time_us_median,
                "run": r.run_time_s,
            }
        )
    table = to_table(
        rows,
        [
            ("allocator", "allocator", None),
            ("fuel", "fuel N·s", ".4g"),
            ("settle", "settled s", None),
            ("att", "att err °", ".3g"),
            ("pos", "pos err m", ".3g"),
            ("st", "opt/sat/off/fail", None),
            ("t", "alloc µs", ".0f"),
            ("run", "run s", ".2f"),
        ],
    )
    notes = [
        "settled = settling time; att err, pos err = errors at the end; "
        "opt/sat/off/fail = allocations optimal, saturated, out of limits, failed; "
        "alloc µs = median allocate() time; run s = wall time of the run."
    ]
    clipped = [f"{r.allocator} ({r.clipped_steps})" for r in results if r.clipped_steps]
    if clipped:
        notes.append(
            "commands outside the thruster limits were limited by the plant in "
            f"{', '.join(clipped)} steps"
        )
    compile_s = sum(r.compile_time_s for r in results)
    if compile_s > 0:
        notes.append(f"first run includes {compile_s:.2f} s compiling or loading the kernel")
    wrap = [line for text in notes for line in textwrap.wrap(text, 80, subsequent_indent="  ")]
    head = [line for text in head for line in textwrap.wrap(text, 80, subsequent_indent="  ")]
    return "\n".join([*head, "", table, "", *wrap])


def _scenario(args: argparse.Namespace) -> Any:
    from thrustalloc.sim import default_scenario, load_scenario
    from thrustalloc.sim.modulator import check_pulses

    sc = load_scenario(args.scenario) if args.scenario else default_scenario()
    if args.min_on_time is not None and args.pulses is None and sc.pulses is None:
        raise OptionError("--min-on-time: needs --pulses MODE (or pulses in the scenario)")
    if args.pulses is not None or args.min_on_time is not None:
        pulses = dict(sc.pulses or {})
        if args.pulses is not None:
            pulses["mode"] = args.pulses
        if args.min_on_time is not None:
            t_min = number(args.min_on_time, "--min-on-time", OptionError, text=True)
            if t_min < 0:
                raise OptionError(f"--min-on-time {t_min:g}: expected seconds >= 0")
            pulses["min_on_time"] = t_min
        try:
            check_pulses(pulses, sc.layout, sc.control_period)
        except Exception as exc:
            raise OptionError(f"--pulses/--min-on-time: {exc}") from None
        sc = sc.replace(pulses=pulses)
    return sc


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc simulate``."""
    from thrustalloc.plots.allocations import FIGURE_FORMATS

    outputs = [("--output", args.output, None), ("--plot", args.plot, FIGURE_FORMATS)]
    check_output_paths(outputs, inputs=[args.scenario])
    if args.plot:
        if args.runs is not None:
            raise OptionError("--plot: draws single runs; leave it out with --runs")
        from thrustalloc.plots.allocations import require_matplotlib

        require_matplotlib()  # a missing matplotlib stops before any work
    if args.runs is None and (args.scheduler is not None):
        raise OptionError("--scheduler: only for campaigns; add --runs N")
    counts = campaign_counts(args) if args.runs is not None else ()
    from thrustalloc.sim import simulate

    allocators = parse_allocators(args.allocators)
    sc = _scenario(args)
    if sc.sources:  # the layout file a scenario names is an input too
        check_output_paths(outputs, inputs=[args.scenario, *sc.sources])
    if args.runs is not None:
        return run_campaign(args, sc, allocators, counts)
    results = simulate(sc, allocators, backend=args.backend)
    if args.format == "json":
        text = to_json(records_for_export(results))
    elif args.format == "csv":
        text = to_csv(_csv_rows(records_for_export(results)), list(RECORD_KEYS))
    else:
        text = format_table(results, sc)
    emit(text, args.output)
    if args.plot:
        from thrustalloc.plots.allocations import save_figure
        from thrustalloc.sim.plots import plot_simulation

        save_figure(plot_simulation(results, settling=sc.settling), args.plot)
    return 0

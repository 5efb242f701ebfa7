"""``thrustalloc simulate``: allocators in a closed loop, one manoeuvre each."""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
from collections.abc import Iterable, Sequence
from typing import Any

from thrustalloc.cli._args import check_output_paths, parse_allocators
from thrustalloc.cli._format import FORMATS, emit, plain, to_csv, to_json
from thrustalloc.errors import OptionError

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
        type=float,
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
            if not math.isfinite(args.min_on_time) or args.min_on_time < 0:
                raise OptionError(f"--min-on-time {args.min_on_time:g}: expected seconds >= 0")
            pulses["min_on_time"] = args.min_on_time
        try:
            check_pulses(pulses, sc.layout, sc.control_period)
        except Exception as exc:
            raise OptionError(f"--pulses/--min-on-time: {exc}") from None
        sc = sc.replace(pulses=pulses)
    return sc


def _pct(d: dict[str, float | None], keys: tuple[str, ...], fmt: str) -> str:
    return "/".join("-" if d[k] is None else format(d[k], fmt) for k in keys)


def format_campaign(result: Any, scenario: Any) -> str:
    """The campaign summary, one row per allocator, for people."""
    from thrustalloc.cli._format import to_table

    d = result.dispersions
    runs = result.summary[0]["runs"] if result.summary else 0
    head = [
        f"{scenario.name}: campaign of {runs} runs per allocator, seed {result.seed}",
        f"dispersions: initial attitude {d.attitude_deg:g}°, rate {d.rate_deg_s:g}°/s, "
        f"misalignment {d.misalignment_deg:g}°, thrust scale {d.thrust_scale * 100:g} %, "
        f"centre of mass {d.com_offset_m * 1e3:g} mm (1 sigma)"
        + (f", event times ±{d.event_time_s:g} s" if d.event_time_s else "")
        + (f", a random thruster {d.random_failure}" if d.random_failure else ""),
    ]
    rows = []
    for s in result.summary:
        rows.append(
            {
                "allocator": s["allocator"],
                "settled": f"{s['settled']}/{s['runs']}",
                "fuel": _pct(s["fuel_Ns"], ("p5", "p50", "p95"), ".3g"),
                "settle": _pct(s["settling_time_s"], ("p50", "p95"), ".0f"),
                "att": _pct(s["final_attitude_error_deg"], ("p50", "p95"), ".2g"),
                "pos": _pct(s["final_position_error_m"], ("p50", "p95"), ".2g"),
            }
        )
    table = to_table(
        rows,
        [
            ("allocator", "allocator", None),
            ("settled", "settled", None),
            ("fuel", "fuel N·s", None),
            ("settle", "settle s", None),
            ("att", "att err °", None),
            ("pos", "pos err m", None),
        ],
    )
    note = (
        "Percentiles over the runs: fuel p5/p50/p95, the others p50/p95; settled = runs "
        "that settled, settle s over those; att err, pos err = errors at the end; "
        "maxima and every run in --format json or csv."
    )
    lines = [ln for t in head for ln in textwrap.wrap(t, 80, subsequent_indent="  ")]
    return "\n".join([*lines, "", table, "", *textwrap.wrap(note, 80, subsequent_indent="  ")])


def _campaign_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [
        {**r, "statuses": " ".join(f"{k}={v}" for k, v in r["statuses"].items())} for r in records
    ]


def _campaign_text(result: Any, sc: Any, fmt: str) -> str:
    """The campaign in ``fmt``; an interrupted one is marked incomplete in each format."""
    records = result.records()
    if fmt == "json":
        import json

        doc = {
            "seed": result.seed,
            "complete": result.complete,
            "runs_requested": result.requested,
            "dispersions": {k: plain(v) for k, v in vars(result.dispersions).items()},
            "summary": list(result.summary),
            "runs": records,
        }
        return json.dumps(doc, indent=2, default=plain)
    if fmt == "csv":
        rows = _campaign_rows(records)
        text = to_csv(rows, list(rows[0]) if rows else ["run"])
        if not result.complete:
            text = text.rstrip("\n") + f"\n{_INCOMPLETE_CSV} {_finished(result)}\n"
        return text
    text = format_campaign(result, sc)
    if not result.complete:
        text = f"INCOMPLETE (interrupted): {_finished(result)}\n{text}"
    return text


#: The last line of an interrupted campaign's CSV starts with this.
_INCOMPLETE_CSV = "# incomplete (interrupted):"


def _finished(result: Any) -> str:
    done = ", ".join(f"{s['allocator']} {s['runs']}" for s in result.summary)
    return f"runs finished of {result.requested} per allocator: {done or 'none'}"


def _run_campaign(
    args: argparse.Namespace, sc: Any, allocators: list[str] | None, counts: tuple[int, ...]
) -> int:
    from thrustalloc.cli.cdop import scheduler_option
    from thrustalloc.interrupts import Interrupted, sigint_held
    from thrustalloc.sim import campaign

    runs, chunk, seed = counts
    scheduler = scheduler_option(args.scheduler)  # an address is checked here
    try:
        result = campaign(
            sc,
            allocators,
            runs=runs,
            seed=seed,
            backend=args.backend,
            scheduler=scheduler,
            chunk_size=chunk,
            progress=False if args.quiet else None,
        )
    except Interrupted as exc:
        with sigint_held():  # a second Ctrl-C cannot cut the file
            emit(_campaign_text(exc.partial, sc, args.format), args.output)
            where = f"written to {args.output}" if args.output not in (None, "-") else "above"
            print(
                f"thrustalloc simulate: interrupted: {_finished(exc.partial)} "
                f"({where}, marked incomplete)",
                file=sys.stderr,
            )
        return INTERRUPTED
    emit(_campaign_text(result, sc, args.format), args.output)
    return 0


#: Exit code after Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED = 130


def _counts(args: argparse.Namespace) -> tuple[int, ...]:
    """``--runs``, ``--chunk-size``, ``--seed`` checked (runs within the limit)."""
    from thrustalloc.sim.campaign import MAX_RUNS
    from thrustalloc.validate import parse_int, parse_positive_int

    runs = parse_positive_int(args.runs, "--runs")
    if runs > MAX_RUNS:
        raise OptionError(
            f"--runs {runs:,}: above the limit of {MAX_RUNS:,} runs per allocator; run "
            "several campaigns with different --seed values"
        )
    chunk = parse_positive_int(args.chunk_size, "--chunk-size")
    seed = parse_int(args.seed, "--seed", minimum=0)
    return runs, chunk, seed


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
    counts = _counts(args) if args.runs is not None else ()
    from thrustalloc.sim import simulate

    allocators = parse_allocators(args.allocators)
    sc = _scenario(args)
    if sc.sources:  # the layout file a scenario names is an input too
        check_output_paths(outputs, inputs=[args.scenario, *sc.sources])
    if args.runs is not None:
        return _run_campaign(args, sc, allocators, counts)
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

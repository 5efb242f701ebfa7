"""``thrustalloc simulate --runs N``: a campaign, its table, JSON and CSV, and Ctrl-C.

An interrupted campaign (Ctrl-C) keeps the runs that finished and writes them as a
complete one would be written, marked incomplete: JSON has ``"complete": false`` and
``"runs_requested"``; CSV ends with a line that starts with :data:`INCOMPLETE_CSV`;
the table starts with ``INCOMPLETE (interrupted)``. The command then says on one line
how many runs finished and exits with :data:`INTERRUPTED`.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from typing import Any

from thrustalloc.cli._format import emit, plain, to_csv

__all__ = [
    "INCOMPLETE_CSV",
    "INTERRUPTED",
    "campaign_counts",
    "campaign_text",
    "format_campaign",
    "run_campaign",
]

#: Exit code after Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED = 130

#: The last line of an interrupted campaign's CSV starts with this.
INCOMPLETE_CSV = "# incomplete (interrupted):"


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


def campaign_text(result: Any, sc: Any, fmt: str) -> str:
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
            text = text.rstrip("\n") + f"\n{INCOMPLETE_CSV} {_finished(result)}\n"
        return text
    text = format_campaign(result, sc)
    if not result.complete:
        text = f"INCOMPLETE (interrupted): {_finished(result)}\n{text}"
    return text


def _finished(result: Any) -> str:
    """How many runs of each allocator finished, for the line and the marks."""
    done = ", ".join(f"{s['allocator']} {s['runs']} of {result.requested}" for s in result.summary)
    return f"runs finished: {done or 'none'}"


def run_campaign(
    args: argparse.Namespace, sc: Any, allocators: list[str] | None, counts: tuple[int, ...]
) -> int:
    """Fly the campaign and write it; on Ctrl-C write what finished and return 130."""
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
            emit(campaign_text(exc.partial, sc, args.format), args.output)
            where = f"written to {args.output}" if args.output not in (None, "-") else "above"
            print(
                f"thrustalloc simulate: interrupted: {_finished(exc.partial)} "
                f"({where}, marked incomplete)",
                file=sys.stderr,
            )
        return INTERRUPTED
    emit(campaign_text(result, sc, args.format), args.output)
    return 0


def campaign_counts(args: argparse.Namespace) -> tuple[int, ...]:
    """``--runs``, ``--chunk-size``, ``--seed`` checked (runs within the limit)."""
    from thrustalloc.sim.campaigns import check_runs
    from thrustalloc.validate import parse_int, parse_positive_int

    runs = check_runs(args.runs, "--runs")
    chunk = parse_positive_int(args.chunk_size, "--chunk-size")
    seed = parse_int(args.seed, "--seed", minimum=0)
    return runs, chunk, seed

"""``thrustalloc cdop``: distinct CDOP values of the full-rank subsets (the paper's Table 2)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
from collections.abc import Callable, Iterator
from math import comb, sqrt
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from thrustalloc.cli._args import check_output_path
from thrustalloc.cli._format import FORMATS, to_csv, to_json, to_table
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import column_norms_sq, layout_rank
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.files import load_config
from thrustalloc.parallel import Scheduler, parse_positive_int, resolve_scheduler
from thrustalloc.spanning import positive_span
from thrustalloc.subsets import DEFAULT_CHUNK
from thrustalloc.sweeps import iter_cdop_blocks

__all__ = [
    "add_parser",
    "add_run_options",
    "explain_empty",
    "parse_sizes",
    "run",
    "scheduler_option",
]

#: Groups collected before the table is written as a stream (fixed column widths).
_BUFFERED = 100_000

#: Rows formatted at a time when streaming.
_SLICE = 20_000

_COLUMNS = [("size", "thrusters", None), ("cdop", "CDOP", ".4f"), ("subsets", "subsets", None)]


def parse_sizes(text: str, n: int) -> list[int]:
    """Parse ``"7-9"``, ``"7,8"`` or ``"7"`` into subset sizes within ``1..n``.

    Raises
    ------
    OptionError
        For text that is not a size list, a reversed range, or a size outside ``1..n``.
    """
    sizes: list[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise OptionError(
                f"--sizes {text!r}: expected sizes like 7-9 or 7,8,9 (whole numbers)"
            ) from None
        if b < a:
            raise OptionError(f"--sizes {text!r}: the range {a}-{b} is reversed; write {b}-{a}")
        sizes.extend(range(a, b + 1))
    if not sizes or min(sizes) < 1 or max(sizes) > n:
        raise OptionError(
            f"--sizes {text!r}: sizes must lie in 1..{n} (the layout has {n} thrusters)"
        )
    return sorted(set(sizes))


def scheduler_option(text: str | None) -> Scheduler:
    """``--scheduler`` checked (an address must answer) before any work."""
    try:
        return resolve_scheduler(text)
    except ThrustAllocError as exc:
        raise type(exc)(f"--{exc}") from None


def add_run_options(p: argparse.ArgumentParser, *, chunk: bool = True) -> None:
    """``--scheduler``, ``--quiet`` (and ``--chunk-size``): where and how a long run goes."""
    p.add_argument(
        "--scheduler",
        help="run the chunks on Dask: 'local' (a cluster of one worker per core, started "
        "and closed here), 'local:N', or the address of a running scheduler "
        "(tcp://host:port); default: in this process",
    )
    if chunk:
        p.add_argument(
            "--chunk-size",
            default=str(DEFAULT_CHUNK),
            help=f"subsets per chunk of work (default {DEFAULT_CHUNK}; memory ~200 bytes "
            "per subset in flight)",
        )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (it is shown only on a terminal, for runs of a few seconds)",
    )


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``cdop`` subcommand."""
    p = sub.add_parser(
        "cdop",
        help="CDOP of every full-rank thruster subset, grouped by value (Table 2)",
        description=(
            "For each subset size, every distinct CDOP value among the subsets whose D has "
            "rank 6, and how many subsets have it. Subsets are enumerated in chunks, in "
            "bounded memory; rows are written as each size completes."
        ),
    )
    p.add_argument(
        "config",
        nargs="?",
        default="paper16",
        help="built-in layout name or layout file (default: paper16)",
    )
    p.add_argument("--sizes", default="7-9", help="subset sizes, e.g. 7-9 or 7,8 (default: 7-9)")
    p.add_argument(
        "--controllable",
        action="store_true",
        help="count only subsets that positively span R^6 (6-DOF control with push-only "
        "thrusters), not merely rank 6",
    )
    p.add_argument("--format", choices=FORMATS, default="table", help="output format")
    p.add_argument("--output", help="write to this file instead of standard output")
    add_run_options(p)
    p.set_defaults(run=run)


def explain_empty(config: ThrusterConfig, sizes: list[int], controllable: bool) -> str:
    """Why no subset of these sizes counts: one line for the reader."""
    listed = _size_text(sizes)
    rank = layout_rank(config)
    if rank < 6:
        return f"no subset has rank 6: the layout's D has rank {rank}"
    if controllable:
        if max(sizes) < 7:
            return (
                f"no subset of {listed} thrusters can positively span R^6: "
                "that takes at least 7 thrusters"
            )
        if not positive_span(config):
            return (
                "no subset positively spans R^6: the whole layout does not (see thrustalloc check)"
            )
        return f"no subset of {listed} thrusters positively spans R^6; try larger sizes"
    if max(sizes) < 6:
        return (
            f"no subset of {listed} thrusters can have rank 6: D has 6 rows, so it takes "
            "at least 6 thrusters"
        )
    return f"no subset of {listed} thrusters has rank 6"


def _size_text(sizes: list[int]) -> str:
    if len(sizes) > 2 and sizes == list(range(sizes[0], sizes[-1] + 1)):
        return f"{sizes[0]}-{sizes[-1]}"
    return (
        ", ".join(str(s) for s in sizes[:-1]) + (" or " if len(sizes) > 1 else "") + str(sizes[-1])
    )


Block = tuple[int, NDArray[np.float64], NDArray[np.int64]]


def _stream_format(
    fmt: str, config: ThrusterConfig, sizes: list[int]
) -> tuple[str, Callable[[Block, bool], str], str]:
    """Header, block formatter ``(block, first) -> text`` and footer of a streamed output."""
    if fmt == "json":

        def block_json(b: Block, first: bool) -> str:
            k = b[0]
            rows = [
                textwrap.indent(json.dumps({"size": k, "cdop": v, "subsets": c}, indent=2), "  ")
                for v, c in zip(b[1].tolist(), b[2].tolist(), strict=True)
            ]
            return ("" if first else ",\n") + ",\n".join(rows)

        return "[\n", block_json, "\n]\n"
    if fmt == "csv":

        def block_csv(b: Block, _first: bool) -> str:
            k = b[0]
            return "".join(
                f"{k},{v:.17g},{c}\n" for v, c in zip(b[1].tolist(), b[2].tolist(), strict=True)
            )

        return "size,cdop,subsets\n", block_csv, ""
    # widths fixed in advance from what the rows can hold
    top = sorted(column_norms_sq(config).tolist(), reverse=True)[: max(sizes)]
    w1 = max(len("thrusters"), len(str(max(sizes))))
    w2 = max(len("CDOP"), len(f"{sqrt(sum(top)):.4f}"))
    w3 = max(len("subsets"), len(str(max(comb(config.n, k) for k in sizes))))
    header = f"{'thrusters':>{w1}}  {'CDOP':>{w2}}  {'subsets':>{w3}}\n"
    header += f"{'-' * w1}  {'-' * w2}  {'-' * w3}\n"

    def block_table(b: Block, _first: bool) -> str:
        k = f"{b[0]:>{w1}}"
        return "".join(
            f"{k}  {v:>{w2}.4f}  {c:>{w3}}\n"
            for v, c in zip(b[1].tolist(), b[2].tolist(), strict=True)
        )

    return header, block_table, ""


def _write(
    out: TextIO,
    blocks: Iterator[Block],
    fmt: str,
    config: ThrusterConfig,
    sizes: list[int],
    empty: Callable[[], str],
) -> set[int]:
    """Write every group; up to ``_BUFFERED`` rows exactly as the shared formatters do.

    Larger results are streamed block by block with column widths fixed in advance.
    An empty table is replaced by ``empty()``, the reason there are no rows.
    """
    seen: set[int] = set()
    held: list[Block] = []
    rows = 0
    for b in blocks:
        held.append(b)
        seen.add(b[0])
        rows += len(b[1])
        if rows >= _BUFFERED:
            break
    else:  # everything fits: the shared formatters
        records = [
            {"size": k, "cdop": v, "subsets": c}
            for k, vs, cs in held
            for v, c in zip(vs.tolist(), cs.tolist(), strict=True)
        ]
        if fmt == "json":
            text = to_json(records)
        elif fmt == "csv":
            text = to_csv(records, ["size", "cdop", "subsets"])
        else:
            text = to_table(records, _COLUMNS) if records else empty()
        out.write(text.rstrip("\n") + "\n")
        return seen
    header, fmt_block, footer = _stream_format(fmt, config, sizes)
    out.write(header)
    first = True
    for k, values, counts in _chain(held, blocks):
        seen.add(k)
        for i in range(0, len(values), _SLICE):  # bounded text in memory at once
            out.write(fmt_block((k, values[i : i + _SLICE], counts[i : i + _SLICE]), first))
            first = False
    out.write(footer)
    return seen


def _chain(head: list[Block], rest: Iterator[Block]) -> Iterator[Block]:
    yield from head
    yield from rest


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc cdop``."""
    target = check_output_path(args.output, inputs=[args.config])
    config = load_config(args.config)
    sizes = parse_sizes(args.sizes, config.n)
    chunk = parse_positive_int(args.chunk_size, "--chunk-size")
    scheduler = scheduler_option(args.scheduler)
    groups = iter_cdop_blocks(
        config,
        sizes,
        controllable=args.controllable,
        chunk=chunk,
        scheduler=scheduler,
        progress=False if args.quiet else None,
    )

    def empty() -> str:
        return explain_empty(config, sizes, args.controllable)

    if target is None:
        seen = _write(sys.stdout, groups, args.format, config, sizes, empty)
    else:  # written beside the target and renamed when complete: never a partial file
        partial = target.with_name(target.name + ".partial")
        try:
            with open(partial, "w", encoding="utf-8") as out:
                seen = _write(out, groups, args.format, config, sizes, empty)
            os.replace(partial, target)
        except OSError as exc:  # e.g. the disk is full; the path itself was checked up front
            raise OptionError(f"--output {target}: cannot write: {exc.strerror or exc}") from None
        finally:
            partial.unlink(missing_ok=True)
    missing = [k for k in sizes if k not in seen]
    if missing and (seen or args.format != "table"):
        note = explain_empty(config, missing, args.controllable)
        print(f"thrustalloc cdop: note: {note}", file=sys.stderr)
    return 0

"""The ``thrustalloc`` command line: one module per subcommand, formatting only.

Every subcommand module exposes ``add_parser(subparsers)`` and ``run(args) -> int``.
Results come from the library; this package only parses, calls and prints.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from typing import Any

from thrustalloc.cli import backends, cdop, check, compare, export_c, montecarlo, simulate
from thrustalloc.errors import ThrustAllocError

__all__ = ["main"]

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = (compare, cdop, check, montecarlo, simulate, export_c, backends)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit code 2.

    An argument that starts like a negative number (``-0.2:0.2:5``, ``-1e-3``,
    ``-.5,0,.5``) is a value, not an option, so ``--com-offsets -0.2:0.2:5`` works
    without ``=`` (no option of this program looks like a negative number).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand."""
    parser = _Parser(
        prog="thrustalloc",
        description="Spacecraft thruster control allocation and layout diagnostics.",
    )
    from thrustalloc import __version__

    parser.add_argument("--version", action="version", version=f"thrustalloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in COMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code (0 success, 2 bad input, 130 Ctrl-C)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.run(args))
    except ThrustAllocError as exc:
        print(f"thrustalloc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into head
        return 0
    except KeyboardInterrupt:  # Ctrl-C: one line, and the shell's code for SIGINT
        print(f"thrustalloc {args.command}: interrupted", file=sys.stderr)
        return 130

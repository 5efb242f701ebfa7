"""Argument checks shared by the subcommands, run before any work is done.

:func:`check_output_path` vets an ``--output`` or ``--plot`` file (its folder exists,
it is not a directory, it is not one of the command's input files);
:func:`parse_allocators` turns ``--allocators a,b`` into names, checked by the library's
one check (:func:`thrustalloc.allocators.selection.allocator_names`), so an unknown name
has one wording everywhere; :func:`parse_failed` and :func:`parse_stuck` read the
failed thrusters of ``--failed`` and ``--stuck``.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

from thrustalloc._input import short
from thrustalloc.errors import OptionError
from thrustalloc.numeric import number

__all__ = [
    "check_output_path",
    "check_output_paths",
    "parse_allocators",
    "parse_failed",
    "parse_stuck",
]


def _same_file(a: Path, b: Path) -> bool:
    """True if ``a`` and ``b`` name one file (existing or to be written)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except (OSError, ValueError):
        return False


def _is_input(out: Path, source: str | Path) -> bool:
    """True if writing ``out`` would overwrite the existing input file ``source``.

    A built-in name (``paper16``) that is not a file in the working folder is no file.
    """
    try:
        src = Path(str(source))
        return src.is_file() and out.exists() and os.path.samefile(out, src)
    except (OSError, ValueError):
        return False


def _try_write(p: Path, flag: str, text: str) -> None:
    """Refuse ``p`` unless a file can really be written there (not only by permissions).

    Permission bits do not tell everything (root, a read-only mount, an immutable
    folder): a new file is created and removed in the folder (the result is written
    there in the same way), an existing regular file is opened for appending, which
    leaves it as it is. A device or FIFO is not opened (it would block).
    """
    try:
        if p.is_file():
            with open(p, "a", encoding="utf-8"):
                pass
        elif not p.exists():
            fd, probe = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".probe")
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise OptionError(
            f"{flag} {text}: cannot write there ({exc.strerror or exc}); choose another folder"
        ) from None


def check_output_path(
    path: str | Path | None,
    flag: str = "--output",
    *,
    inputs: Iterable[str | Path | None] = (),
    suffixes: Sequence[str] | None = None,
) -> Path | None:
    """Return ``path`` as a ``Path`` if the command may write there, else raise.

    Parameters
    ----------
    path : str or Path or None
        The file to write; None (the flag not given) and ``"-"`` (standard output,
        unless ``suffixes`` asks for a file) pass through as None.
    flag : str
        The option's name, for the message.
    inputs : iterable of str or Path or None
        Files the command reads (layout, demands, scenario): writing onto one of them
        is refused. Built-in names that are not files are ignored.
    suffixes : sequence of str, optional
        Allowed extensions (e.g. ``(".png", ".svg", ".pdf")`` for a figure).

    Raises
    ------
    OptionError
        One line naming the flag, the path and the fix: an empty name, a wrong
        extension, a directory, a folder that does not exist or is not a folder or not
        writable, an existing file that cannot be written, or an input file.
    """
    if path is None:
        return None
    text = str(path)
    if text == "-" and suffixes is None:
        return None  # standard output
    if not text.strip():
        raise OptionError(f"{flag}: empty file name")
    if any(ord(ch) < 32 for ch in text):
        raise OptionError(f"{flag} {short(text)}: control characters in the file name")
    p = Path(text)
    try:
        if text.endswith(("/", os.sep)) or p.is_dir():
            raise OptionError(f"{flag} {text}: is a directory; give a file name")
        if suffixes is not None and p.suffix.lower() not in suffixes:
            raise OptionError(
                f"{flag} {text}: unknown extension {p.suffix or '(none)'!r}; "
                f"use one of {', '.join(suffixes)}"
            )
        parent = p.parent
        if not parent.exists():
            raise OptionError(f"{flag} {text}: folder {parent} does not exist; create it first")
        if not parent.is_dir():
            raise OptionError(f"{flag} {text}: {parent} is not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OptionError(f"{flag} {text}: cannot write into folder {parent}")
        if p.exists() and not os.access(p, os.W_OK):
            raise OptionError(f"{flag} {text}: the file exists and is not writable")
        _try_write(p, flag, text)
    except OSError as exc:
        raise OptionError(f"{flag} {text}: not usable: {exc.strerror or exc}") from None
    for source in inputs:
        if source is not None and _is_input(p, source):
            raise OptionError(
                f"{flag} {text}: is an input file of this command; writing would "
                "overwrite it, give another file name"
            )
    return p


def check_output_paths(
    paths: Sequence[tuple[str, str | Path | None, Sequence[str] | None]],
    inputs: Iterable[str | Path | None] = (),
) -> list[Path | None]:
    """Check several ``(flag, path, suffixes)`` at once; two flags may not share a file.

    Raises
    ------
    OptionError
        As :func:`check_output_path`, or when two flags name the same file.
    """
    inputs = list(inputs)
    out = [check_output_path(p, flag, inputs=inputs, suffixes=s) for flag, p, s in paths]
    given = [(flag, p) for (flag, _, _), p in zip(paths, out) if p is not None]
    for i, (flag_a, a) in enumerate(given):
        for flag_b, b in given[i + 1 :]:
            if _same_file(a, b):
                raise OptionError(f"{flag_a} and {flag_b}: both name {a}; give two files")
    return out


def check_table_and_figure(
    output: str | None, plot: str | None, inputs: Iterable[str | Path | None]
) -> None:
    """``--output`` and ``--plot`` checked, and matplotlib there for a plot: before any work.

    Raises
    ------
    OptionError
        As :func:`check_output_paths` (``--plot`` in a figure format).
    ImportError
        With ``plot`` given and matplotlib not installed.
    """
    from thrustalloc.plots.allocations import FIGURE_FORMATS

    check_output_paths([("--output", output, None), ("--plot", plot, FIGURE_FORMATS)], inputs)
    if plot:
        from thrustalloc.plots import require_matplotlib

        require_matplotlib()  # a missing matplotlib stops before any work


def parse_allocators(text: str | None, flag: str = "--allocators") -> list[str] | None:
    """Allocator names from ``"pinv,lp"``; None when the flag was not given.

    Raises
    ------
    OptionError
        For an empty list or name, an unknown allocator (listing the registered ones)
        or a name given twice.

    Examples
    --------
    >>> parse_allocators("pinv, lp")
    ['pinv', 'lp']
    """
    if text is None:
        return None
    from thrustalloc.allocators import available_allocators
    from thrustalloc.allocators.selection import allocator_names

    names = [p.strip() for p in text.split(",")]
    if not all(names):
        available = list(available_allocators())
        raise OptionError(
            f"{flag} {short(text)}: empty name; give allocator names like "
            f"{','.join(available[:3])} (available: {', '.join(available)})"
        )
    return list(allocator_names(names, where=flag))


def parse_failed(items: Sequence[str] | None) -> list[str]:
    """Thruster names from ``--failed A,B --failed C``.

    Raises
    ------
    OptionError
        For an empty name (e.g. ``A,,B``).
    """
    names: list[str] = []
    for item in items or ():
        for part in item.split(","):
            name = part.strip()
            if not name:
                raise OptionError(
                    f"--failed {short(item)}: empty thruster name; give names like T1,T5"
                )
            names.append(name)
    return names


def parse_stuck(items: Sequence[str] | None) -> dict[str, float]:
    """Stuck thrusters from ``--stuck T3=0.02 T7=0.01`` (also comma-separated).

    Raises
    ------
    OptionError
        For an item that is not ``NAME=THRUST`` with a number, or a name given twice.
    """
    out: dict[str, float] = {}
    for item in items or ():
        for part in item.split(","):
            name, eq, value = part.rpartition("=")
            name = name.strip()
            try:
                thrust = number(value, "--stuck", OptionError, text=True)
            except OptionError:
                thrust = math.nan
            if not eq or not name or not math.isfinite(thrust):
                raise OptionError(
                    f"--stuck {short(part)}: expected NAME=THRUST with the thrust in N, "
                    "e.g. T3=0.02"
                )
            if name in out:
                raise OptionError(f"--stuck: thruster {short(name)} given twice")
            out[name] = thrust
    return out

"""The system C compiler: finding it, and building generated code into a shared library.

The compiler is looked up as ``$CC``, then ``cc``, ``gcc`` and ``clang`` on ``PATH``.
Libraries are built once per source text, compiler and flags into a cache folder
(``$THRUSTALLOC_FLIGHT_CACHE``, else ``$XDG_CACHE_HOME/thrustalloc/flight`` or
``~/.cache/thrustalloc/flight``; a private temporary folder when none of these can be
written) and reused by later processes.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from thrustalloc.errors import BackendError, BackendNotFound

__all__ = [
    "STRICT_FLAGS",
    "CompileError",
    "CompilerNotFound",
    "build_library",
    "cache_dir",
    "compile_c",
    "find_compiler",
]

#: The warnings the generated code is held to (tests add ``-Werror``).
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic")

#: Flags of the shared library the Python loader builds.
LIBRARY_FLAGS = (*STRICT_FLAGS, "-O2", "-fPIC", "-shared")

_CANDIDATES = ("cc", "gcc", "clang")


class CompilerNotFound(BackendNotFound):
    """No C compiler was found (``$CC``, ``cc``, ``gcc``, ``clang``)."""


class CompileError(BackendError):
    """The C compiler refused the generated code (its messages are attached)."""


def find_compiler() -> str | None:
    """Path of the C compiler to use, or None when there is none.

    Returns
    -------
    str or None
        ``$CC`` when set (its first word, resolved on ``PATH``), else the first of
        ``cc``, ``gcc``, ``clang`` found.

    Examples
    --------
    >>> cc = find_compiler()
    >>> cc is None or Path(cc).name in ("cc", "gcc", "clang") or "CC" in os.environ
    True
    """
    env = os.environ.get("CC", "").strip()
    if env:
        found = shutil.which(shlex.split(env)[0])
        if found:
            return found
    for name in _CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


def require_compiler() -> str:
    """:func:`find_compiler`, or :class:`CompilerNotFound` saying what to install."""
    cc = find_compiler()
    if cc is None:
        raise CompilerNotFound(
            "no C compiler found ($CC, cc, gcc or clang on PATH): the flight allocator "
            "compiles its generated C code; install one (e.g. apt-get install gcc)"
        )
    return cc


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError:
        return False
    return True


def cache_dir() -> Path:
    """The folder compiled libraries are kept in (created, writable).

    Examples
    --------
    >>> cache_dir().is_dir()
    True
    """
    env = os.environ.get("THRUSTALLOC_FLIGHT_CACHE")
    xdg = os.environ.get("XDG_CACHE_HOME")
    choices = [Path(env)] if env else []
    if xdg:
        choices.append(Path(xdg) / "thrustalloc" / "flight")
    choices.append(Path.home() / ".cache" / "thrustalloc" / "flight")
    for folder in choices:
        if _writable(folder):
            return folder
    return Path(tempfile.mkdtemp(prefix="thrustalloc-flight-"))


def compile_c(
    sources: list[Path], output: Path, flags: tuple[str, ...], cc: str | None = None
) -> None:
    r"""Run the C compiler on ``sources`` (linking ``-lm``); :class:`CompileError` on failure.

    Parameters
    ----------
    sources : list of Path
        C files.
    output : Path
        The object, library or program to write.
    flags : tuple of str
        Compiler flags (e.g. :data:`LIBRARY_FLAGS`).
    cc : str, optional
        The compiler (default :func:`require_compiler`).

    Raises
    ------
    CompileError
        The compiler failed or warned (its messages are in the exception).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / "ok.c").write_text("int f(void) { return 1; }\n")
    >>> compile_c([folder / "ok.c"], folder / "ok.o", (*STRICT_FLAGS, "-c"))
    >>> (folder / "ok.o").is_file()
    True
    """
    cc = cc or require_compiler()
    cmd = [cc, *flags, *map(str, sources), "-o", str(output), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0 or done.stderr.strip():
        raise CompileError(
            f"{Path(cc).name} could not build {output.name} without warnings "
            f"({' '.join(cmd)}):\n{done.stderr.strip()}"
        )


def build_library(prefix: str, header: str, source: str) -> Path:
    """The shared library of a generated pair, compiled once into :func:`cache_dir`.

    Parameters
    ----------
    prefix : str
        The C prefix (names the files).
    header, source : str
        The generated ``prefix.h`` and ``prefix.c``.

    Returns
    -------
    Path
        The library, reused while the text, the compiler and the flags are the same.

    Raises
    ------
    CompilerNotFound
        No C compiler.
    CompileError
        The code does not compile without warnings.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.flight.generate import flight_data
    >>> from thrustalloc.flight.render import render
    >>> lib = build_library("doc", *render(flight_data(ta.load_config("paper16")), "doc"))
    >>> lib.suffix, lib.parent == cache_dir()
    ('.so', True)
    """
    cc = require_compiler()
    key = hashlib.sha256(
        "\0".join([header, source, cc, *LIBRARY_FLAGS, sys.platform]).encode()
    ).hexdigest()[:24]
    folder = cache_dir()
    lib = folder / f"{prefix}-{key}.so"
    if lib.is_file():
        return lib
    with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
        work = Path(tmp)
        (work / f"{prefix}.h").write_text(header)
        (work / f"{prefix}.c").write_text(source)
        built = work / lib.name
        compile_c([work / f"{prefix}.c"], built, LIBRARY_FLAGS, cc)
        os.replace(built, lib)  # atomic: another process may build the same at once
    return lib

"""Fuzzing the generated C allocator: a harness program, built and run (under sanitizers).

:func:`run_fuzz` writes a layout's pair and a harness (``templates/fuzz.c.in``) to a
temporary folder, compiles them with the strict warnings as errors and, by default,
``-fsanitize=address,undefined`` with no recovery, runs the program and returns its
counts. The harness draws demands of every kind (attainable, out of reach, huge up to
the largest double, zero, subnormal, NaN and infinite components, on the attainable
boundary, single-thruster vertices) under random per-cycle limits (including limits
that must be refused) and checks each answer on its own: status, iteration bound,
thrusts inside the limits in force, the wrench of an optimal answer, ``f_min`` on
``failed``.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from numpy.typing import ArrayLike

from thrustalloc.config import ThrusterConfig
from thrustalloc.flight.compiler import STRICT_FLAGS, compile_c, require_compiler
from thrustalloc.flight.generate import flight_data
from thrustalloc.flight.render import c_double, render, template

__all__ = ["SANITIZE_FLAGS", "FuzzReport", "fuzz_source", "run_fuzz"]

#: Flags of a sanitized build: any report stops the program with a non-zero code.
SANITIZE_FLAGS = (
    "-O1",
    "-g",
    "-fno-omit-frame-pointer",
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=all",
)


@dataclass(frozen=True)
class FuzzReport:
    """The counts a fuzz run printed, and what the sanitizers said.

    Attributes
    ----------
    counts : dict of str to float
        ``calls``, ``optimal``, ``saturated``, ``failed``, ``failed_finite`` (failed
        on a finite demand), ``at_bound`` (calls that used the whole iteration bound),
        ``bad`` (answers that broke a check), ``refused`` (invalid limits refused),
        ``max_iterations``, ``bound``, ``max_ns``, ``mean_ns`` (as timed in the run) and
        ``worst_ns`` (with ``retime``): the 16 slowest calls and the one with the most
        pivots, each re-timed from the state it started from (least of 200 runs), the
        largest of these.
    returncode : int
        The program's exit code (non-zero on a bad answer or a sanitizer report).
    stderr : str
        What the program wrote there (sanitizer reports).
    """

    counts: dict[str, float]
    returncode: int
    stderr: str


def _rows(values: ArrayLike, per_line: int = 4) -> str:
    items = [c_double(float(v)) for v in values]  # type: ignore[union-attr]
    return "\n".join(
        "    " + ", ".join(items[k : k + per_line]) + "," for k in range(0, len(items), per_line)
    )


def fuzz_source(
    config: ThrusterConfig, prefix: str, calls: int, seed: int = 1, retime: bool = False
) -> str:
    """The harness program for the pair ``prefix.h``/``prefix.c`` of ``config``.

    Parameters
    ----------
    config : ThrusterConfig
        The layout (its ``D`` and rated ``f_max`` are written into the harness).
    prefix : str
        The pair's prefix.
    calls : int
        Calls to make.
    seed : int, default 1
        Seed of the harness's xorshift generator (non-zero).
    retime : bool, default False
        Keep the state before each call and re-time the slowest calls at the end
        (``worst_ns``; 0 when False).

    Returns
    -------
    str
        C source.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> text = fuzz_source(ta.load_config("paper16"), "adcs", 1000)
    >>> "adcs_allocate(&s, w, x)" in text, "long calls = 1000;" in text
    (True, True)
    """
    fields = {
        "@D@": _rows(config.D.ravel()),
        "@FMAX@": _rows(config.f_max),
        "@CALLS@": str(int(calls)),
        "@SEED@": str(int(seed) or 1),
        "@RETIME@": "200" if retime else "0",
    }
    text = template("fuzz.c.in")
    for key, value in fields.items():
        text = text.replace(key, value)
    return text.replace("@p@", prefix).replace("@P@", prefix.upper())


def run_fuzz(
    config: ThrusterConfig,
    calls: int,
    *,
    sanitize: bool = True,
    seed: int = 1,
    max_rate: ArrayLike | None = None,
    dt: float | None = None,
    opt: str = "-O2",
    retime: bool = False,
) -> FuzzReport:
    """Build the pair of ``config`` and the harness, run ``calls`` fuzzed calls.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    calls : int
        Calls.
    sanitize : bool, default True
        Build with :data:`SANITIZE_FLAGS` (else ``opt``).
    seed : int, default 1
        Harness seed.
    max_rate, dt : optional
        A rate limit, as the ``lp`` options.
    opt : str, default "-O2"
        Optimisation flag of an unsanitized build.
    retime : bool, default False
        Re-time the slowest calls from their own state (``counts["worst_ns"]``).

    Returns
    -------
    FuzzReport

    Raises
    ------
    CompilerNotFound
        No C compiler.
    CompileError
        The pair or the harness does not compile without warnings.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> report = run_fuzz(ta.load_config("paper16"), 2000, sanitize=False)
    >>> report.returncode, report.counts["bad"], report.counts["failed_finite"]
    (0, 0.0, 0.0)
    """
    cc = require_compiler()
    prefix = "fuzzed"
    header, source = render(flight_data(config, max_rate=max_rate, dt=dt), prefix)
    flags = (*STRICT_FLAGS, "-Werror", *(SANITIZE_FLAGS if sanitize else (opt,)))
    with tempfile.TemporaryDirectory(prefix="thrustalloc-fuzz-") as tmp:
        work = Path(tmp)
        (work / f"{prefix}.h").write_text(header)
        (work / f"{prefix}.c").write_text(source)
        (work / "fuzz.c").write_text(fuzz_source(config, prefix, calls, seed, retime))
        program = work / "fuzz"
        compile_c([work / f"{prefix}.c", work / "fuzz.c"], program, flags, cc)
        env = dict(os.environ)
        env.setdefault("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0")
        env.setdefault("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
        done = subprocess.run([str(program)], capture_output=True, text=True, check=False, env=env)
    counts: dict[str, float] = {}
    for item in done.stdout.split():
        key, _, value = item.partition("=")
        if value:
            counts[key] = float(value)
    return FuzzReport(counts, done.returncode, done.stderr)

"""The generated C itself: strict compiles, what it links, its data, its call graph, fuzzing.

* ``cc -std=c99 -Wall -Wextra -Werror -pedantic`` at -O0, -O2 and -Os, with and without a
  rate limit, and under ``-fsanitize=address,undefined``;
* only ``<math.h>`` and ``<string.h>``: the object's undefined symbols are the libm and
  libc functions the code calls and nothing else (no allocator, no I/O), it has no
  writable data (no global mutable state), its call graph has no cycle (no recursion);
* every constant reads back to the Python value bit for bit (``%.17g``);
* fuzzing under the sanitizers (FUZZ_CALLS calls per layout, 10^6 under
  THRUSTALLOC_LONG=1): no report, no bad answer, no call past the iteration bound, no
  failure on a finite demand.
"""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest
from flight_cases import CC, FUZZ_CALLS, LAYOUTS, layout, needs_cc

import thrustalloc as ta
from thrustalloc.flight.compiler import STRICT_FLAGS, compile_c
from thrustalloc.flight.fuzz import run_fuzz
from thrustalloc.flight.generate import ITERATION_BOUND, flight_data
from thrustalloc.flight.render import render

pytestmark = needs_cc

#: What the object may leave for the linker: libm and the two libc string functions.
ALLOWED_UNDEFINED = {"fabs", "memcpy", "memset"}


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """paper16 with a rate limit, written to a folder."""
    folder = tmp_path_factory.mktemp("pair")
    src = ta.export_c(ta.load_config("paper16"), folder, "pair", max_rate=0.05, dt=0.1)
    return folder, src


@pytest.mark.parametrize(("opt", "rate"), [("-O0", False), ("-O2", True), ("-Os", False)])
def test_the_pair_compiles_with_every_warning_as_an_error(tmp_path, opt, rate):
    cfg = ta.load_config("paper16")
    options = {"max_rate": 0.05, "dt": 0.1} if rate else {}
    src = ta.export_c(cfg, tmp_path, "strict", **options)
    compile_c([src.source], tmp_path / "strict.o", (*STRICT_FLAGS, "-Werror", opt, "-c"))
    assert (tmp_path / "strict.o").stat().st_size > 0


def test_only_math_and_string_are_included(pair):
    _folder, src = pair
    includes = re.findall(r"#include\s*[<\"]([^>\"]+)[>\"]", src.source.read_text())
    assert sorted(includes) == ["math.h", "pair.h", "string.h"]
    assert "#include" not in src.header.read_text()
    code = re.sub(r"/\*.*?\*/", "", src.source.read_text(), flags=re.S)  # no comments
    for word in ("malloc", "calloc", "realloc", "free", "printf", "alloca", "goto"):
        assert not re.search(rf"\b{word}\b", code), word
    # every variable at file scope is static const data
    assert not re.findall(r"^(?:static )?(?!static|typedef|const)\w[^(;]*=", code, re.M)
    assert len(re.findall(r"^static const double \w+\[\d+\] = \{", code, re.M)) >= 14


def _symbols(obj) -> list[tuple[str, str]]:
    out = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        parts = line.split()
        rows.append((parts[-2], parts[-1]))
    return rows


def test_no_dynamic_memory_no_io_no_writable_data(pair, tmp_path):
    _folder, src = pair
    obj = tmp_path / "pair.o"
    compile_c([src.source], obj, (*STRICT_FLAGS, "-Werror", "-O2", "-c"))
    symbols = _symbols(obj)
    undefined = {name for kind, name in symbols if kind == "U"}
    assert undefined <= ALLOWED_UNDEFINED, undefined - ALLOWED_UNDEFINED
    # writable data would be global mutable state: .data and .bss stay empty (the table
    # of the three LPs holds pointers, so it sits in .data.rel.ro: read-only once loaded)
    heads = subprocess.run(["objdump", "-h", str(obj)], capture_output=True, text=True).stdout
    for line in heads.splitlines():
        parts = line.split()
        if len(parts) > 2 and parts[1] in (".data", ".bss"):
            assert int(parts[2], 16) == 0, line
    table = subprocess.run(["objdump", "-t", str(obj)], capture_output=True, text=True).stdout
    where = {p[-1]: p[3] for p in (ln.split() for ln in table.splitlines()) if len(p) >= 6}
    assert where["PROBLEMS"].startswith((".data.rel.ro", ".rodata"))
    assert all(
        not sec.startswith((".data", ".bss")) or sec.startswith(".data.rel.ro")
        for name, sec in where.items()
    ), where
    exported = sorted(name for kind, name in symbols if kind == "T")
    assert exported == sorted(
        f"pair_{f}"
        for f in (
            "allocate",
            "allocate_many",
            "init",
            "reset_limits",
            "set_limits",
            "set_previous",
            "state_size",
        )
    )


def _call_graph(text: str) -> dict[str, set[str]]:
    """Functions defined in ``text`` and the defined functions each one calls."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    heads = list(re.finditer(r"^(?:static )?[a-z_][\w ]*?\b(\w+)\(([^;{]*)\)\s*\{", text, re.M))
    names = {m.group(1) for m in heads}
    graph = {}
    for k, m in enumerate(heads):
        end = heads[k + 1].start() if k + 1 < len(heads) else len(text)
        body = text[m.end() : end]
        graph[m.group(1)] = {c for c in re.findall(r"\b(\w+)\s*\(", body) if c in names}
    return graph


def test_no_function_calls_itself_directly_or_not(pair):
    graph = _call_graph(pair[1].source.read_text())
    kernels = {f"{f}{k}" for f in ("simplex", "entering", "pivot", "factor") for k in range(3)}
    assert {"chain", "settle", "pair_allocate", *kernels} <= set(graph)
    state = dict.fromkeys(graph, 0)  # 0 new, 1 on the path, 2 done

    def visit(f: str, path: list[str]) -> None:
        state[f] = 1
        for g in graph[f]:
            assert state[g] != 1, f"recursion: {' -> '.join([*path, f, g])}"
            if state[g] == 0:
                visit(g, [*path, f])
        state[f] = 2

    for f in graph:
        if state[f] == 0:
            visit(f, [])


def test_every_constant_reads_back_bit_for_bit():
    cfg = ta.load_config("paper16")
    data = flight_data(cfg, weights=np.linspace(1, 2, cfg.n), length=0.37)
    _, source = render(data, "bits")
    for name, values in data.arrays.items():
        m = re.search(rf"static const double {name}\[(\d+)\] = \{{(.*?)\}};", source, re.S)
        assert m is not None, name
        text = [t.strip() for t in m.group(2).split(",") if t.strip()]
        read = np.array([float("inf") if t == "INFINITY" else float(t) for t in text])
        assert int(m.group(1)) == len(values)
        assert np.array_equal(read, values), name  # every bit
    # the cost keeps the tie-break (no two thrusters weigh the same)
    assert len(set(data.arrays["C0"].tolist())) == cfg.n


def test_the_header_states_the_iteration_bound_as_a_function_of_n(pair):
    header = pair[1].header.read_text()
    a, b = ITERATION_BOUND
    assert f"#define PAIR_MAX_ITERATIONS ({a} * (PAIR_N + 13) + {b})" in header
    assert "#define PAIR_N 16" in header


@pytest.mark.parametrize("name", LAYOUTS)
def test_fuzz_under_the_sanitizers(name):
    cfg = layout(name)
    options = {"max_rate": 0.3, "dt": 0.1} if name == "random28" else {}
    report = run_fuzz(cfg, FUZZ_CALLS, sanitize=True, seed=cfg.n, **options)
    assert report.returncode == 0, report.stderr[-3000:]
    assert "runtime error" not in report.stderr
    assert "AddressSanitizer" not in report.stderr
    c = report.counts
    assert c["calls"] == FUZZ_CALLS
    assert c["bad"] == 0  # every answer checked by the harness on its own
    assert c["at_bound"] == 0 and c["max_iterations"] < c["bound"]
    assert c["failed_finite"] == 0  # failed only for NaN and infinite demands
    assert c["failed"] > 0 and c["saturated"] > 0 and c["optimal"] > 0
    assert c["refused"] > 0  # invalid limits were tried, and refused


def test_the_sanitizers_catch_a_fault_in_this_harness(tmp_path):
    """The sanitized build is armed: an out-of-bounds write is reported and fails."""
    bad = tmp_path / "bad.c"
    bad.write_text("int main(void) { int a[2]; int i = 2; a[i] = 1; return a[0]; }\n")
    exe = tmp_path / "bad"
    compile_c([bad], exe, ("-O0", "-g", "-fsanitize=address,undefined"), CC)
    done = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    assert done.returncode != 0 and "AddressSanitizer" in done.stderr

"""docs/guide/flight.md: its C program compiles and prints what the page shows; doctests."""

from __future__ import annotations

import doctest
import importlib
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from flight_cases import needs_cc

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.flight.compiler import STRICT_FLAGS, compile_c

pytestmark = needs_cc

PAGE = Path(__file__).resolve().parents[2] / "docs" / "guide" / "flight.md"


def _blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", PAGE.read_text(), re.S)


def test_the_c_program_of_the_page_prints_what_the_page_shows(tmp_path):
    (program,) = _blocks("c")
    (tmp_path / "main.c").write_text(program)
    src = ta.export_c(ta.load_config("paper16"), tmp_path)
    exe = tmp_path / "demo"
    compile_c([tmp_path / "main.c", src.source], exe, (*STRICT_FLAGS, "-Werror", "-O2"))
    done = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    shown = next(b for b in _blocks("console") if "./demo" in b)
    expected = shown.split("$ ./demo\n", 1)[1]
    assert done.stdout == expected
    # and it is what the library answers
    cfg = ta.load_config("paper16")
    lp = ta.allocator("lp", cfg)
    a = lp.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03])
    lines = done.stdout.splitlines()
    assert lines[0].startswith(f"status 0 fuel {a.fuel:.9f} ")
    lp.set_limits(f_max={2: 0.0})
    assert lp.allocate([0.003, 0.004, 0.005, 0.01, 0.02, 0.03]).status.value == "optimal"
    far = lp.allocate([0, 0, 0, 1.0, 0, 0])
    assert far.status.value == "saturated"
    assert far.message.endswith(f"weighted L1 wrench error {float(lines[2].split()[-1]):.6g} N")


def test_the_command_of_the_page(tmp_path, capsys, monkeypatch):
    shown = next(b for b in _blocks("console") if "export-c" in b)
    command, *output = shown.strip().splitlines()
    argv = command.removeprefix("$ thrustalloc ").split()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "build").mkdir()
    assert main(argv) == 0
    assert capsys.readouterr().out.splitlines() == output
    assert (tmp_path / "build" / "gnc" / "adcs_lp.h").is_file()


def test_the_python_of_the_page(tmp_path, monkeypatch, capsys):
    (code,) = _blocks("python")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "build").mkdir()
    exec(compile(code, str(PAGE), "exec"), {})
    assert "adcs_lp.h" in capsys.readouterr().out
    assert "#define ADCS_LP_RATE_LIMIT 1" in (tmp_path / "build/gnc/adcs_lp.h").read_text()


def test_the_page_states_the_bound_of_the_generator():
    from thrustalloc.flight.generate import ITERATION_BOUND

    a, b = ITERATION_BOUND
    assert f"`NAME_MAX_ITERATIONS = {a} * (NAME_N + 13) + {b}`" in PAGE.read_text()
    assert f"({a * 29 + b} for 16 thrusters, {a * 77 + b} for 64)" in PAGE.read_text()


@pytest.mark.parametrize(
    "module",
    [
        "thrustalloc.flight.abi",
        "thrustalloc.flight.compiler",
        "thrustalloc.flight.export",
        "thrustalloc.flight.fuzz",
        "thrustalloc.flight.generate",
        "thrustalloc.flight.loader",
        "thrustalloc.flight.render",
    ],
)
def test_docstring_examples_run(module):
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS, extraglobs={"np": np})
    assert result.failed == 0
    assert result.attempted > 0

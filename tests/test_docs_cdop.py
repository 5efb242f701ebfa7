"""docs/guide/cdop-at-scale.md: its commands run, its Python block gives the values it states.

The page shows command output only through ``{command-output}`` directives (generated
when the site is built); here each of those commands runs and must succeed. The page's
```python block runs, and each comment after an expression states its value: numbers
to the digits printed, other values as Python literals.
"""

import ast
import re
import shlex
from decimal import Decimal
from pathlib import Path

import pytest

from thrustalloc.cli import main

PAGE = Path(__file__).resolve().parents[1] / "docs" / "guide" / "cdop-at-scale.md"
TEXT = PAGE.read_text(encoding="utf-8")
COMMANDS = re.findall(r"^```\{command-output\} (.+)$", TEXT, re.M)
BLOCKS = re.findall(r"^```python\n(.*?)^```$", TEXT, re.M | re.S)


def test_the_page_has_commands_and_a_python_block():
    assert len(COMMANDS) >= 4 and len(BLOCKS) == 1


@pytest.mark.parametrize("command", COMMANDS)
def test_each_shown_command_runs(capsys, command):
    argv = shlex.split(command)
    assert argv[0] == "thrustalloc"
    assert main(argv[1:]) == 0
    assert capsys.readouterr().out.strip()


def _matches(value, claim):
    try:
        Decimal(claim)
    except ArithmeticError:
        return value == ast.literal_eval(claim)
    places = -Decimal(claim).as_tuple().exponent
    return abs(value - float(claim)) <= 0.5 * 10.0**-places + 1e-12


def test_the_python_block_states_its_values():
    namespace: dict = {}
    checked = 0
    for line in BLOCKS[0].splitlines():
        code, _, claim = line.partition("  # ")
        if claim and not re.match(r"^\s*[\w.]+\s*=[^=]", code):
            value = eval(code, namespace)
            values = value if isinstance(value, tuple) and "," in code else (value,)
            claims = [claim] if len(values) == 1 else [c.strip() for c in claim.split(", ")]
            assert len(claims) == len(values), line
            assert all(_matches(v, c) for v, c in zip(values, claims, strict=True)), line
            checked += 1
        else:
            exec(code, namespace)
    assert checked == 3

"""Every ```python block of README.md and of docs/**/*.md runs as written and gives the
values it claims.

The blocks of one page run in order in one namespace, as a reader would type them into
one session (a later block may use names an earlier one defined), in a temporary
folder of that page. A block fenced ```python no-run is not run; the test reports it
as skipped and says so.

What a comment claims: a comment after an *expression* statement states its value::

    result.status  # Status.OPTIMAL
    result.fuel, result.active  # 0.06 N, (0, 2, 3, 8, 9, 11)
    bad.message  # 'thrust outside limits: T5 = -0.00375 N < f_min 0 N; ...'
    result.thrusts  # ...

A tuple expression has one claim per element, separated by commas. A claim is ``...``
(not checked), a number with an optional unit (equal to the printed digits: ``2.569``
means within 0.0005), a Python literal (strings ending in ``...`` are prefixes), or a
dotted name such as ``Status.OPTIMAL`` or ``True``; an explanation may follow after
``:`` or in parentheses. Comments after assignments and on their own line are prose.
"""

from __future__ import annotations

import ast
import enum
import math
import re
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP_DIRS = {"_build", "jupyter_execute", "notebooks", "_templates", "api"}
# pages whose blocks their own test module runs (with rules of its own)
OWN_TESTS = {
    "docs/guide/plant.md": "tests/test_docs_plant.py",
    "docs/guide/flight.md": "tests/flight/test_flight_docs.py",
}
DOC_PAGES = sorted(
    p
    for p in (ROOT / "docs").rglob("*.md")
    if not SKIP_DIRS & set(p.relative_to(ROOT / "docs").parts)
    and str(p.relative_to(ROOT)) not in OWN_TESTS
)
PAGES = [ROOT / "README.md", *DOC_PAGES]
NO_RUN = "no-run"
UNITS = ("N·m", "N", "m", "s", "ms", "µs", "us", "%", "rad", "deg", "°")

_FENCE = re.compile(r"^```(\w[\w-]*)?([^\n`]*)$")


@dataclass(frozen=True)
class Block:
    """A fenced ```python block of a page."""

    line: int  # first line of code, 1-based
    info: str  # the fence's info string after "python"
    code: str
    page: str = "README.md"

    @property
    def runs(self) -> bool:
        return NO_RUN not in self.info.split()


def python_blocks(text: str) -> list[Block]:
    """Every ```python fenced block, in order."""
    blocks: list[Block] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i].strip())
        if m and lines[i].strip() != "```":
            lang, info = m.group(1) or "", m.group(2).strip()
            j = i + 1
            while j < len(lines) and lines[j].strip() != "```":
                j += 1
            if lang == "python":
                blocks.append(Block(i + 2, info, "\n".join(lines[i + 1 : j]) + "\n"))
            i = j + 1
        else:
            i += 1
    return blocks


def _page_name(path: Path) -> str:
    return str(path.relative_to(ROOT))


BLOCKS = [
    Block(b.line, b.info, b.code, _page_name(page))
    for page in PAGES
    for b in python_blocks(page.read_text(encoding="utf-8"))
]


# ---------------------------------------------------------------------- claims
class ClaimSyntaxError(ValueError):
    """A comment after an expression that is not a value claim."""


def _split_top(text: str, parts: int) -> list[str]:
    """Split at top-level commas (outside brackets and quotes) into at most ``parts``."""
    out, depth, quote, start = [], 0, "", 0
    k = 0
    while k < len(text):
        ch = text[k]
        if quote:
            if ch == "\\":
                k += 1
            elif ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0 and len(out) < parts - 1:
            out.append(text[start:k])
            start = k + 1
        k += 1
    out.append(text[start:])
    return [p.strip() for p in out]


def _literal_end(text: str) -> int:
    """End index of the string or bracketed literal at the start of ``text``."""
    depth, quote = 0, ""
    for k, ch in enumerate(text):
        if quote:
            if ch == "\\":
                continue
            if ch == quote and (k == 0 or text[k - 1] != "\\"):
                quote = ""
                if depth == 0:
                    return k + 1
        elif ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
            if depth == 0:
                return k + 1
    raise ClaimSyntaxError(f"unterminated literal in {text!r}")


_NUMBER = re.compile(r"[-+]?(\d[\d_]*\.?\d*|\.\d+)([eE][-+]?\d+)?")
_NAME = re.compile(r"[A-Za-z_][\w.]*")


def parse_claim(text: str) -> tuple[str, Any]:
    """``(kind, value)`` of one claim: ``("any", None)``, ``("number", Decimal)``,
    ``("literal", object)``, ``("name", str)``."""
    text = text.strip()
    if text.startswith("..."):
        rest = text[3:]
        kind, value = "any", None
    elif text[:1] in "'\"([{":
        end = _literal_end(text)
        try:
            value = ast.literal_eval(text[:end])
        except (ValueError, SyntaxError):
            raise ClaimSyntaxError(f"not a Python literal: {text[:end]!r}") from None
        kind, rest = "literal", text[end:]
    elif m := _NUMBER.match(text):
        kind, value, rest = "number", Decimal(m.group().replace("_", "")), text[m.end() :]
        stripped = rest.lstrip()
        for unit in sorted(UNITS, key=len, reverse=True):
            if stripped.startswith(unit) and not stripped[len(unit) : len(unit) + 1].isalnum():
                rest = stripped[len(unit) :]
                break
    elif m := _NAME.match(text):
        kind, value, rest = "name", m.group(), text[m.end() :]
    else:
        raise ClaimSyntaxError(f"not a value: {text!r}")
    rest = rest.strip()
    if rest and not rest.startswith((":", "(", "—", ";")):
        raise ClaimSyntaxError(
            f"{text!r}: after the value {text[: len(text) - len(rest)].strip()!r} comes "
            f"{rest!r}; put an explanation after ':' or in parentheses"
        )
    return kind, value


def _tolerance(d: Decimal) -> float:
    return 0.5 * 10.0 ** d.as_tuple().exponent


def _floats(x: Any) -> np.ndarray | None:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    return arr


def check_claim(actual: Any, kind: str, claim: Any, ns: dict[str, Any], what: str) -> None:
    """Assert ``actual`` is what the claim says (``what`` names it in the failure)."""
    if kind == "any":
        return
    if kind == "number":
        assert isinstance(actual, (int, float, np.integer, np.floating)), (
            f"{what}: claimed the number {claim}, got {actual!r}"
        )
        assert not isinstance(actual, bool), f"{what}: claimed {claim}, got {actual!r}"
        assert math.isclose(float(actual), float(claim), rel_tol=0, abs_tol=_tolerance(claim)), (
            f"{what}: claimed {claim}, got {actual!r}"
        )
        return
    if kind == "name":
        if isinstance(actual, enum.Enum) and claim == f"{type(actual).__name__}.{actual.name}":
            return
        try:
            expected = eval(claim, dict(ns))  # a name defined by the README (or a builtin)
        except Exception:
            raise AssertionError(f"{what}: claimed {claim}, got {actual!r}") from None
        assert actual == expected, f"{what}: claimed {claim} = {expected!r}, got {actual!r}"
        return
    # literal
    if isinstance(claim, str):
        assert isinstance(actual, str), f"{what}: claimed the text {claim!r}, got {actual!r}"
        if claim.endswith("..."):
            assert actual.startswith(claim[:-3]), f"{what}: claimed {claim!r}, got {actual!r}"
        else:
            assert actual == claim, f"{what}: claimed {claim!r}, got {actual!r}"
        return
    if isinstance(claim, (tuple, list)) and any(isinstance(c, float) for c in claim):
        got = _floats(actual)
        want = np.asarray(claim, dtype=float)
        assert got is not None and got.shape == want.shape, (
            f"{what}: claimed {claim}, got {actual!r}"
        )
        decimals = max(
            (len(repr(c).split(".")[1]) for c in claim if isinstance(c, float) and "." in repr(c)),
            default=0,
        )
        np.testing.assert_allclose(got, want, rtol=0, atol=0.5 * 10.0**-decimals, err_msg=what)
        return
    if isinstance(claim, tuple) and isinstance(actual, np.ndarray):
        actual = tuple(actual.tolist())
    if isinstance(claim, tuple) and isinstance(actual, list):
        actual = tuple(actual)
    assert actual == claim, f"{what}: claimed {claim!r}, got {actual!r}"


def _comment_on_last_line(source_lines: list[str], node: ast.stmt) -> str | None:
    line = source_lines[node.end_lineno - 1]
    tail = line[node.end_col_offset :]
    m = re.match(r"\s*#\s?(.*)$", tail)
    return m.group(1).strip() if m else None


def run_block(block: Block, ns: dict[str, Any]) -> int:
    """Execute ``block`` statement by statement in ``ns``; check each claim.

    Returns the number of values checked.
    """
    tree = ast.parse(block.code, filename=f"{block.page}:{block.line}")
    source_lines = block.code.splitlines()
    checked = 0
    for node in tree.body:
        where = f"{block.page} line {block.line + node.lineno - 1}"
        comment = _comment_on_last_line(source_lines, node)
        if not isinstance(node, ast.Expr) or not comment:
            code = compile(ast.Module([node], []), where, "exec")
            exec(code, ns)
            continue
        value = eval(compile(ast.Expression(node.value), where, "eval"), ns)
        values, parts = [value], [comment]
        if isinstance(node.value, ast.Tuple):
            split = _split_top(comment, len(node.value.elts))
            if len(split) > 1:  # one claim per element (else one claim for the tuple)
                assert len(split) == len(node.value.elts), (
                    f"{where}: {len(node.value.elts)} values but {len(split)} claims in "
                    f"{comment!r}"
                )
                values, parts = list(value), split
        for k, (v, part) in enumerate(zip(values, parts)):
            try:
                kind, claim = parse_claim(part)
            except ClaimSyntaxError as exc:
                raise AssertionError(
                    f"{where}: the comment {comment!r} is not a value claim ({exc}); write "
                    "the value, or '...', or move the prose to its own comment line"
                ) from None
            check_claim(v, kind, claim, ns, f"{where}, value {k + 1}")
            checked += kind != "any"
    return checked


# ---------------------------------------------------------------------- the tests
@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """One namespace and scratch folder per page; each block runs at most once."""
    return {"tmp": tmp_path_factory, "pages": {}}


def _session(sessions, page: str) -> dict[str, Any]:
    if page not in sessions["pages"]:
        folder = sessions["tmp"].mktemp(page.replace("/", "_").replace(".", "_"))
        sessions["pages"][page] = {"ns": {"__name__": "__doc__"}, "done": set(), "folder": folder}
    return sessions["pages"][page]


def _run_upto(index: int, sessions, monkeypatch) -> int:
    page = BLOCKS[index].page
    session = _session(sessions, page)
    monkeypatch.chdir(session["folder"])
    checked = 0
    for i, block in enumerate(BLOCKS[: index + 1]):
        if block.page != page or i in session["done"] or not block.runs:
            continue
        session["done"].add(i)
        checked = run_block(block, session["ns"])
    return checked


def test_pages_have_python_blocks():
    assert len([b for b in BLOCKS if b.runs and b.page == "README.md"]) >= 1
    pages = {b.page for b in BLOCKS if b.runs}
    assert len(pages) >= 10, pages  # README and the pages of the guide


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=[f"{b.page}:{b.line}" for b in BLOCKS])
def test_python_block(index, sessions, monkeypatch):
    block = BLOCKS[index]
    if not block.runs:
        pytest.skip(f"{block.page} line {block.line}: block fenced ```python {NO_RUN}, not run")
    _run_upto(index, sessions, monkeypatch)


# ---------------------------------------------------------------------- the checker itself
def test_claim_parser_and_checker_catch_wrong_values():
    ns: dict[str, Any] = {}
    ok = Block(1, "", "x = 2.5691\nx  # 2.569\nx, 'ab'  # 2.569 N, 'ab'\n(1, 2)  # (1, 2)\n")
    assert run_block(ok, ns) == 4
    for code, why in (
        ("2.571  # 2.569\n", r"claimed 2\.569, got 2\.571"),  # off in the printed digits
        ("'abc'  # 'abd'\n", r"claimed 'abd', got 'abc'"),
        ("'abc'  # 'abd...'\n", r"claimed 'abd\.\.\.', got 'abc'"),
        ("(1, 2)  # (1, 3)\n", r"claimed \(1, 3\), got \(1, 2\)"),
        ("True  # False\n", r"claimed False = False, got True"),
        ("[0.5, 0.25]  # [0.5, 0.26]\n", r"Not equal to tolerance(.|\n)*0\.26 \(DESIRED\)"),
        ("3  # three apples\n", r"the comment 'three apples' is not a value claim"),  # prose
        ("1, 2  # 1\n", r"claimed the number 1, got \(1, 2\)"),  # one claim for two values
        ("1, 2, 3  # 1, 2\n", r"3 values but 2 claims in '1, 2'"),  # fewer claims than values
    ):
        with pytest.raises(AssertionError, match=why):
            run_block(Block(1, "", code), {})
    assert parse_claim("Status.OPTIMAL: it is") == ("name", "Status.OPTIMAL")
    assert parse_claim("0.06 N") == ("number", Decimal("0.06"))
    assert parse_claim("'a: b; ...'") == ("literal", "a: b; ...")
    assert parse_claim("... (varies)") == ("any", None)


def test_fence_info_marks_blocks_that_do_not_run():
    text = "x\n```python\na = 1\n```\n```python no-run\nraise SystemExit\n```\n```bash\nls\n```\n"
    blocks = python_blocks(text)
    assert [b.runs for b in blocks] == [True, False]
    assert blocks[0].line == 3 and blocks[0].code == "a = 1\n"

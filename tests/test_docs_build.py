"""The documentation builds with no warning, and what it shows comes from the code.

``sphinx-build -W`` (``nitpicky`` on) runs every ``command-output`` command, executes
every notebook and renders the API and CLI references; a broken reference, a failing
command or a failing notebook cell fails the build and so this test. The built pages
are then checked against the code they document.
"""

from __future__ import annotations

import re
import subprocess
import sys
from html import unescape
from pathlib import Path

import pytest

pytest.importorskip("sphinx", reason="the docs extra (sphinx, myst-nb, ...) is not installed")
pytest.importorskip("myst_nb", reason="the docs extra (myst-nb) is not installed")

from thrustalloc.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-j",
            "2",  # two reader processes: notebooks and command outputs overlap
            "-b",
            "html",
            "-d",
            str(out / ".doctrees"),
            str(DOCS),
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=1200,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-6000:]
    return out


def _text(page: Path) -> str:
    return unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8")))


@pytest.mark.slow
def test_every_notebook_is_executed_with_outputs_and_no_warning(site):
    notebooks = sorted((ROOT / "notebooks").glob("*.ipynb"))
    assert notebooks
    for nb in notebooks:
        page = site / "notebooks" / f"{nb.stem}.html"
        html = page.read_text(encoding="utf-8")
        assert "cell_output" in html, f"{nb.name}: no outputs rendered"
        assert "Traceback" not in html and "Warning" not in _text(page), nb.name


@pytest.mark.slow
def test_cli_reference_is_the_parsers_help(site):
    import argparse

    text = _text(site / "cli.html")
    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert len(sub.choices) >= 6
    for name, command in sub.choices.items():  # an alias maps to its command's parser
        assert f"usage: {command.prog}" in text, name
        assert f"thrustalloc {name}" in text, name
        for option in command._option_string_actions:
            assert option in text, f"{command.prog} {option}"


@pytest.mark.slow
def test_api_reference_has_a_page_per_public_name(site):
    import thrustalloc

    for name in thrustalloc.__all__:
        if name.startswith("_"):
            continue
        assert (site / "api" / "generated" / f"thrustalloc.{name}.html").is_file(), name


@pytest.mark.slow
def test_command_outputs_are_rendered(site):
    text = _text(site / "guide" / "analysis.html")
    assert "$ thrustalloc cdop" in text and "2.7857" in text
    assert "no subset of 7 thrusters positively spans" in text

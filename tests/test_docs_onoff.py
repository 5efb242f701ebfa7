"""docs/guide/onoff.md: its code runs, its closed-loop and speed tables are the scripts'.

Every python block runs in order in one namespace (blocks fenced ```python basilisk
need Basilisk: skipped without it, an error with THRUSTALLOC_REQUIRE_BASILISK=1). The
page's table must be :func:`table` of the numbers in ``onoff_closed_loop.json``, as
``benchmarks/closed_loop_onoff.py --write-docs`` writes both. With
``THRUSTALLOC_LONG=1`` the manoeuvres are flown again and must give those numbers.
The speed section must be what ``benchmarks/bench_onoff.py --write-docs`` makes of
the numbers it saved in ``onoff_speed.json`` (timings are measured there, never here).
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import pytest
from test_doc_blocks import python_blocks, run_block

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guide"


def _script(name: str = "closed_loop_onoff"):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def test_page_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    blocks = python_blocks((GUIDE / "onoff.md").read_text(encoding="utf-8"))
    have = importlib.util.find_spec("Basilisk") is not None
    ns: dict = {"__name__": "__onoff_page__"}
    ran = 0
    for block in blocks:
        if "basilisk" in block.info.split() and not have:
            if os.environ.get("THRUSTALLOC_REQUIRE_BASILISK") == "1":
                raise ImportError("THRUSTALLOC_REQUIRE_BASILISK=1 but Basilisk is not installed")
            continue
        run_block(block, ns)
        ran += 1
    assert ran == (2 if have else 1)
    assert "optimal" in capsys.readouterr().out
    if have:
        assert ns["module"].period == 0.1


def _saved() -> dict:
    return json.loads((GUIDE / "onoff_closed_loop.json").read_text(encoding="utf-8"))


def test_the_page_shows_the_table_of_the_saved_numbers():
    script = _script()
    page = (GUIDE / "onoff.md").read_text(encoding="utf-8")
    start = page.index(script.MARK_BEGIN) + len(script.MARK_BEGIN)
    shown = page[start : page.index(script.MARK_END)].strip()
    rows = _saved()["rows"]
    assert shown == script.table(rows)
    runs = {(r["layout"], r["run"]) for r in rows}
    for layout in ("paper16", "rcs12"):
        for run in ("onoff", "lp + plain", "lp + schmitt", "lp + remainder"):
            assert (layout, run) in runs
    assert (GUIDE / "onoff_closed_loop.png").stat().st_size > 10_000


@pytest.mark.skipif(os.environ.get("THRUSTALLOC_LONG") != "1", reason="THRUSTALLOC_LONG=1 only")
def test_flying_again_gives_the_saved_numbers():
    script, saved = _script(), _saved()
    rows, _ = script.fly(saved["duration_s"])
    for got, want in zip(rows, saved["rows"], strict=True):
        for key in ("fuel_Ns", "final_m", "rms60_deg", "openings", "not_optimal"):
            assert got[key] == pytest.approx(want[key], rel=1e-6, abs=1e-9), (got["run"], key)


def test_the_page_shows_the_speed_of_the_saved_benchmark():
    script = _script("bench_onoff")
    page = (GUIDE / "onoff.md").read_text(encoding="utf-8")
    start = page.index(script.MARK_BEGIN) + len(script.MARK_BEGIN)
    shown = page[start : page.index(script.MARK_END)].strip()
    saved = json.loads((GUIDE / "onoff_speed.json").read_text(encoding="utf-8"))
    assert shown == script.shown(saved)
    rows = {r["layout"]: r for r in saved["rows"]}
    assert set(rows) == {"paper16", "random28"}
    for r in rows.values():
        assert r["calls"] == 10_000 and sum(r["statuses"].values()) == r["calls"]
        assert r["above_gap"] == 0  # no optimal answer without its proved gap
        assert r["median_ms"] <= r["p99_ms"] <= r["worst_ms"]

"""One job per module: no module of ``thrustalloc/`` or ``solvers/`` over 400 lines.

The compiled kernels (``_*_kernel.py``: numba functions that are one loop by design) are
the only exemption, and the exemption list is checked against the files, so a kernel
cannot hide a module and a new kernel cannot go unnoticed.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (ROOT / "thrustalloc", ROOT / "solvers")
MAX_LINES = 400

#: The compiled kernels, exempt from the line limit.
KERNELS = {
    "solvers/_branch_kernel.py",
    "solvers/_polish_kernel.py",
    "solvers/_simplex_kernel.py",
    "thrustalloc/_span_kernel.py",
    "thrustalloc/allocators/_limits_kernel.py",
    "thrustalloc/allocators/_qp_kernel.py",
    "thrustalloc/allocators/_rows_kernel.py",
}


def _modules() -> dict[str, Path]:
    return {
        path.relative_to(ROOT).as_posix(): path for base in PACKAGES for path in base.rglob("*.py")
    }


MODULES = _modules()


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_modules_are_found() -> None:
    assert "thrustalloc/config.py" in MODULES and "solvers/base.py" in MODULES
    assert len(MODULES) > 100


def test_the_exemptions_are_exactly_the_kernels() -> None:
    kernels = {name for name, path in MODULES.items() if path.match("_*_kernel.py")}
    assert kernels == KERNELS


@pytest.mark.parametrize("name", sorted(set(MODULES) - KERNELS))
def test_module_within_the_line_limit(name: str) -> None:
    lines = _lines(MODULES[name])
    assert lines <= MAX_LINES, f"{name}: {lines} lines, over {MAX_LINES}; split it by job"


def test_line_count_is_that_of_wc() -> None:
    """The count is of lines as ``wc -l`` counts them (a last line ends with a newline)."""
    path = MODULES["thrustalloc/config.py"]
    assert _lines(path) == path.read_bytes().count(b"\n")

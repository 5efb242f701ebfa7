import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = (
    "cvxpy",
    "osqp",
    "clarabel",
    "daqp",
    "highspy",
    "qpsolvers",
    "scipy.optimize",
    "matplotlib",
    "yaml",
    "numba",
    "llvmlite",
)


@pytest.mark.slow
def test_wheel_installs_solvers_only_as_thrustalloc_solvers(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("thrustalloc-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"thrustalloc", next(t for t in top if t.endswith(".dist-info"))}
    assert "thrustalloc/solvers/__init__.py" in names
    assert "thrustalloc/solvers/problems.py" in names
    assert "thrustalloc/data/paper16.toml" in names
    assert "thrustalloc/data/paper-table1.csv" in names
    assert "thrustalloc/py.typed" in names


def test_import_thrustalloc_imports_no_solver_or_plot_package():
    code = (
        "import sys, thrustalloc, thrustalloc.solvers\n"
        "cfg = thrustalloc.load_config('paper16')\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]"


def test_python_m_thrustalloc_works():
    out = subprocess.run(
        [sys.executable, "-m", "thrustalloc", "cdop", "--sizes", "7"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0 and "2.8071" in out.stdout

"""Wall time of the set-up commands on a fresh clone, in a fresh virtual environment.

    python benchmarks/bench_setup.py [--order readme|reverse] [--no-tests]

Clones this checkout (its committed HEAD) into a temporary folder, makes a new venv
there with an empty cache folder (``XDG_CACHE_HOME``: pip's cache and the compiled
kernels' cache both start empty, as on a new machine), and times, in the README's
order: ``pip install .``, ``thrustalloc compare`` twice (the first compiles the LP
kernel), ``pip install -e ".[test]"``, ``python -m pytest``; ``--order reverse`` runs
the test command first, then ``pip install .`` and ``thrustalloc compare``. Both
end with ``pip uninstall -y thrustalloc`` and list what of thrustalloc is left in
site-packages (nothing, when all is well). Exits 1 when a command fails or something
is left.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: str, cwd: Path, env: dict[str, str], log: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    with log.open("a") as out:
        out.write(f"\n$ {cmd}\n")
        out.flush()
        rc = subprocess.run(cmd, shell=True, cwd=cwd, env=env, stdout=out, stderr=out).returncode
    return time.perf_counter() - t0, rc


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--order", choices=("readme", "reverse"), default="readme")
    p.add_argument("--no-tests", action="store_true", help="skip python -m pytest")
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="thrustalloc-setup-"))
    clone, venv, cache = tmp / "clone", tmp / "venv", tmp / "cache"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("THRUSTALLOC_", "NUMBA_"))}
    env.update(
        PATH=f"{venv / 'bin'}{os.pathsep}{env['PATH']}",
        VIRTUAL_ENV=str(venv),
        XDG_CACHE_HOME=str(cache),
    )
    log = tmp / "log.txt"
    install = ["pip install .", "thrustalloc compare", "thrustalloc compare"]
    test = ['pip install -e ".[test]"'] + ([] if args.no_tests else ["python -m pytest"])
    steps = install + test if args.order == "readme" else test + install
    print(f"fresh clone and venv in {tmp} (log: {log}), order: {args.order}")
    failed = False
    for cmd in steps:
        seconds, rc = _run(cmd, clone, env, log)
        print(f"{seconds:8.1f} s  exit {rc}  {cmd}", flush=True)
        failed |= rc != 0
    seconds, rc = _run("pip uninstall -y thrustalloc", clone, env, log)
    print(f"{seconds:8.1f} s  exit {rc}  pip uninstall -y thrustalloc")
    site = next((venv / "lib").glob("python*/site-packages"))
    left = sorted(str(q.relative_to(site)) for q in site.glob("*thrustalloc*"))
    print(f"left in site-packages after uninstall: {left or 'nothing'}")
    return 1 if failed or left or rc else 0


if __name__ == "__main__":
    sys.exit(main())

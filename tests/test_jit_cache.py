"""Compiled kernels are cached where the user may write, never in the package folder.

An installed copy of the package (``pip install --target``, as a wheel installs it)
runs the kernels in subprocesses: their cache files land in the cache folder, the
package folder is left as pip wrote it, an installation whose package folder, home
and temporary folder are read-only still runs ``thrustalloc simulate`` on the
compiled ``lp`` path, and a first compile says so in one line on a terminal.
"""

from __future__ import annotations

import os
import pty
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from thrustalloc.solvers import jitcache

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = 'name = "short"\nduration = 1.0\nallocators = ["{alloc}"]\n'
# `thrustalloc simulate FILE` (the console script's main), then one compiled lp call
RUN_AND_ALLOCATE = """
import sys
import thrustalloc as ta
from thrustalloc.cli import main
rc = main(["simulate", sys.argv[1]])
a = ta.allocator("lp", ta.load_config("paper16")).allocate([0, 0, 0, 0.01, 0.01, 0.02])
print(a.backend, a.status.value)
sys.exit(rc)
"""
NOTICE = "thrustalloc: compiling the rigid-body integrator with numba, about"


# ---------------------------------------------------------------------- the folder
def _env(monkeypatch, **values: str | None) -> None:
    for key in (jitcache.ENV, "NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "HOME"):
        monkeypatch.delenv(key, raising=False)
    for key, value in values.items():
        if value is not None:
            monkeypatch.setenv(key, value)


def test_cache_dir_takes_the_first_writable_folder(tmp_path, monkeypatch):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    _env(monkeypatch, THRUSTALLOC_CACHE_DIR=str(tmp_path / "mine"))
    assert jitcache.cache_dir() == tmp_path / "mine"
    assert (tmp_path / "mine").is_dir()
    _env(monkeypatch, THRUSTALLOC_CACHE_DIR="", XDG_CACHE_HOME=str(tmp_path / "xdg"))
    assert jitcache.cache_dir() is None  # "" turns caching off
    _env(monkeypatch, NUMBA_CACHE_DIR=str(tmp_path / "nb"), XDG_CACHE_HOME=str(tmp_path))
    assert jitcache.cache_dir() == tmp_path / "nb"
    _env(monkeypatch, XDG_CACHE_HOME=str(tmp_path / "xdg"), HOME=str(blocked))
    assert jitcache.cache_dir() == tmp_path / "xdg" / "thrustalloc"
    _env(monkeypatch, HOME=str(tmp_path / "home"))
    assert jitcache.cache_dir() == tmp_path / "home" / ".cache" / "thrustalloc"
    # a given folder that cannot be written: no caching rather than somewhere else
    _env(monkeypatch, THRUSTALLOC_CACHE_DIR=str(blocked / "sub"))
    assert jitcache.cache_dir() is None


def test_cache_dir_falls_back_to_a_private_temporary_folder(tmp_path, monkeypatch):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    _env(monkeypatch, XDG_CACHE_HOME=str(blocked), HOME=str(blocked))
    private = tmp_path / f"thrustalloc-{os.getuid()}"
    assert jitcache.cache_dir() == private
    assert private.stat().st_mode & 0o777 == 0o700
    private.chmod(0o777)  # anyone could plant files there: not used
    assert jitcache.cache_dir() is None


# ---------------------------------------------------------------------- installed copies
@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The package installed from a wheel into a folder of its own (no dependencies)."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-index",
            "--no-build-isolation",
            "--target",
            str(target),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    assert (target / "thrustalloc" / "solvers" / "_simplex_kernel.py").is_file()
    return target


def _files(folder: Path) -> dict[str, tuple[int, float]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime)
        for p in folder.rglob("*")
        if p.is_file()
    }


def _child_env(site: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "THRUSTALLOC_"))}
    env.update(PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1", **extra)
    return env


def _simulate(folder: Path, alloc: str, env: dict[str, str], **kw):
    scenario = folder / f"{alloc}.toml"
    scenario.write_text(SCENARIO.format(alloc=alloc))
    return subprocess.run(
        [sys.executable, "-m", "thrustalloc", "simulate", str(scenario)],
        env=env,
        cwd=folder,
        text=True,
        **kw,
    )


def _on_terminal(cmd_env: dict[str, str], folder: Path) -> tuple[int, str]:
    """Run the short pinv scenario with standard error on a pseudo-terminal."""
    master, slave = pty.openpty()
    proc = _simulate(folder, "pinv", cmd_env, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child side is closed
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.returncode, b"".join(chunks).decode(errors="replace")


@pytest.mark.slow
def test_kernel_cache_lands_in_the_cache_folder_and_says_so(installed, tmp_path):
    check = subprocess.run(
        [sys.executable, "-c", "import thrustalloc; print(thrustalloc.__file__)"],
        env=_child_env(installed),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    assert check.stdout.strip().startswith(str(installed))
    before = _files(installed)
    cache = tmp_path / "cache"
    env = _child_env(installed, THRUSTALLOC_CACHE_DIR=str(cache))
    rc, err = _on_terminal(env, tmp_path)
    assert rc == 0, err
    assert err.count(NOTICE) == 1 and f"cached in {cache}" in err, err
    assert _files(installed) == before  # nothing written in the package folder
    assert not [p for p in installed.rglob("*") if p.suffix in (".nbi", ".nbc")]
    index = list(cache.rglob("_kernel.integrate_segments-*.nbi"))
    assert index, sorted(cache.rglob("*"))
    # loaded from the cache now: no notice
    rc, err = _on_terminal(env, tmp_path)
    assert rc == 0 and NOTICE not in err, err
    # a compile with standard error not a terminal stays quiet
    env = _child_env(installed, THRUSTALLOC_CACHE_DIR=str(tmp_path / "fresh"))
    out = _simulate(tmp_path, "pinv", env, capture_output=True)
    assert out.returncode == 0 and "thrustalloc: compiling" not in out.stderr, out.stderr
    assert list((tmp_path / "fresh").rglob("*.nbi"))
    assert _files(installed) == before


def _read_only(paths: list[Path], argv: list[str]) -> list[str] | None:
    """``argv`` run with ``paths`` read-only, or None when that cannot be arranged."""
    if os.geteuid() != 0:
        for p in paths:
            for q in [p, *p.rglob("*")]:
                if not q.is_symlink():
                    q.chmod(q.stat().st_mode & ~0o222)
        return argv
    unshare = shutil.which("unshare")
    if unshare is None:
        return None
    probe = subprocess.run(
        [
            unshare,
            "-m",
            "sh",
            "-c",
            f"mount --bind {paths[0]} {paths[0]} && "
            f"mount -o remount,bind,ro {paths[0]} && ! touch {paths[0]}/probe",
        ],
        capture_output=True,
    )
    if probe.returncode != 0:
        return None
    mounts = " && ".join(
        f"mount --bind '{p}' '{p}' && mount -o remount,bind,ro '{p}'" for p in paths
    )
    return [unshare, "-m", "sh", "-c", f'{mounts} && exec "$@"', "sh", *argv]


@pytest.mark.slow
def test_read_only_install_and_home_still_simulate(installed, tmp_path):
    site = tmp_path / "ro-site"
    shutil.copytree(installed, site, symlinks=True)
    home, tmp, work = tmp_path / "home", tmp_path / "tmp", tmp_path / "work"
    for p in (home, tmp, work):
        p.mkdir()
    scenario = work / "lp.toml"
    scenario.write_text(SCENARIO.format(alloc="lp"))
    argv = [sys.executable, "-c", RUN_AND_ALLOCATE, str(scenario)]
    wrapped = _read_only([site, home, tmp], argv)
    if wrapped is None:
        pytest.skip("cannot make folders read-only here (root without mount namespaces)")
    env = _child_env(site, HOME=str(home), TMPDIR=str(tmp))
    env.pop("XDG_CACHE_HOME", None)
    out = subprocess.run(wrapped, env=env, cwd=work, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr and "no locator" not in out.stderr, out.stderr
    row = next(line for line in out.stdout.splitlines() if line.startswith("lp "))
    assert "10/0/0/0" in row, out.stdout  # ten optimal answers
    assert out.stdout.splitlines()[-1] == "simplex optimal", out.stdout  # compiled, no fallback
    assert not list(home.rglob("*")) and not list(tmp.rglob("*"))


def test_njit_caches_only_this_packages_functions(tmp_path, monkeypatch):
    pytest.importorskip("numba", reason="numba is not installed")
    monkeypatch.setenv(jitcache.ENV, str(tmp_path / "cache"))
    namespace: dict[str, object] = {}
    exec("def twice(x):\n    return 2.0 * x\n", namespace)  # no source file: not ours
    twice = jitcache.njit()(namespace["twice"])
    assert twice(1.5) == 3.0
    assert twice._cache.__class__.__name__ == "NullCache"  # compiled, not cached
    assert not list((tmp_path / "cache").rglob("*.nbi"))

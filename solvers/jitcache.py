"""Where numba caches the compiled kernels, and the notice of a first compile.

The compiled kernels (the LP simplex of :mod:`thrustalloc.solvers.dualsimplex_` and the
rigid-body integrator of :mod:`thrustalloc.sim`) are decorated with :func:`njit`,
which caches their machine code in a per-user folder, never beside the installed
source: an installed package folder stays as pip wrote it (so ``pip uninstall``
removes all of it and a later install is not shadowed by left-over files), and a
read-only installation still runs. The folder is the first of these that can be
written:

1. ``$THRUSTALLOC_CACHE_DIR``;
2. ``$NUMBA_CACHE_DIR`` (numba's own setting);
3. ``$XDG_CACHE_HOME/thrustalloc``, else ``~/.cache/thrustalloc``;
4. ``thrustalloc-<uid>`` in the temporary directory, only if it is this user's
   alone (mode 700, not a link);

and when none can be written, the kernels are compiled in every process and not
cached. Setting ``THRUSTALLOC_CACHE_DIR`` to an empty string turns caching off.
A cached kernel is used while its own source and every private module of the
solvers (``solvers/_*.py``, the kernels it may call: ``qp``'s hot path calls the
box-QP kernel) are unchanged; any change compiles it again.

A compile takes seconds; :func:`compile_notice` says so in one line on standard
error when standard error is a terminal, before it starts.

Nothing here is imported by ``import thrustalloc``; numba is imported by :func:`njit`
only.

Examples
--------
>>> from thrustalloc.solvers.jitcache import cache_dir
>>> folder = cache_dir()
>>> folder is None or folder.is_dir()
True
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import platform
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["ENV", "cache_dir", "compile_notice", "njit"]

#: Environment variable that names the cache folder ("" turns caching off).
ENV = "THRUSTALLOC_CACHE_DIR"

_PACKAGE_ROOT = Path(__file__).resolve().parent.parent  # site-packages (or the checkout)


def _writable(folder: Path, *, private: bool = False) -> bool:
    """Create ``folder`` if needed and check that a file can be written in it."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        if private:
            st = os.lstat(folder)
            uid = os.getuid() if hasattr(os, "getuid") else st.st_uid
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or st.st_mode & 0o077:
                return False
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def cache_dir() -> Path | None:
    """Return the folder the compiled kernels are cached in, or None for no caching.

    Returns
    -------
    pathlib.Path or None
        The first writable folder of the list in the module docstring (created if
        needed); None when ``THRUSTALLOC_CACHE_DIR`` is set to an empty string or no
        folder of the list can be written.

    Examples
    --------
    >>> import os
    >>> from thrustalloc.solvers.jitcache import cache_dir
    >>> os.environ["THRUSTALLOC_CACHE_DIR"] = ""
    >>> cache_dir() is None
    True
    >>> del os.environ["THRUSTALLOC_CACHE_DIR"]
    """
    given = os.environ.get(ENV)
    if given is not None:
        return Path(given).expanduser() if given and _writable(Path(given).expanduser()) else None
    candidates = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(os.environ["NUMBA_CACHE_DIR"]).expanduser())
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and Path(xdg).is_absolute():
        candidates.append(Path(xdg) / "thrustalloc")
    with contextlib.suppress(RuntimeError, KeyError):  # no home directory at all
        candidates.append(Path.home() / ".cache" / "thrustalloc")
    for folder in candidates:
        if _writable(folder):
            return folder
    user = os.getuid() if hasattr(os, "getuid") else "user"
    private = Path(tempfile.gettempdir()) / f"thrustalloc-{user}"
    return private if _writable(private, private=True) else None


@functools.lru_cache(maxsize=8)
def _hashed(path: str, mtime: float, size: int) -> bytes:  # noqa: ARG001 - the cache key
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).digest()


def _solver_kernels() -> tuple[bytes, ...]:
    """Content hashes of the solvers' private modules (the compiled kernels among them)."""
    found = []
    for path in sorted(Path(__file__).parent.glob("_*.py")):
        st = path.stat()
        found.append(_hashed(str(path), st.st_mtime, st.st_size))
    return tuple(found)


def _ours(py_file: str) -> bool:
    """Whether ``py_file`` is a module of this package (installed or checked out)."""
    path = Path(py_file)
    try:  # "<string>", "<ipython-...>" and other placeholders are no module's file
        return (
            path.is_absolute() and path.is_file() and path.resolve().is_relative_to(_PACKAGE_ROOT)
        )
    except OSError:
        return False


_LOCATOR: list[type | None] = []  # the installed locator, or None: none could be


def _install_locator() -> bool:
    """Put a numba cache locator first that sends this package's kernels to cache_dir().

    Returns False when this numba's caching module does not have the classes used
    (they are numba internals): the kernels are then compiled without a cache rather
    than cached beside the installed source.
    """
    if _LOCATOR:
        return _LOCATOR[0] is not None
    from numba.core import caching

    try:
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
        base = getattr(caching, "_CacheLocator", None) or caching.CacheLocator
        mixin = caching._SourceFileBackedLocatorMixin
        impl._locator_classes.insert  # noqa: B018 - the list the locator goes into
    except AttributeError:
        _LOCATOR.append(None)
        return False

    class ThrustallocCacheLocator(mixin, base):  # type: ignore[misc,valid-type]
        """Caches a thrustalloc kernel in :func:`cache_dir`, outside the package."""

        def __init__(self, py_func: Any, py_file: str, root: Path) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(root / self.get_suitable_cache_subpath(py_file))

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> Any:
            # a kernel may call the solvers' compiled kernels (qp's calls the box-QP
            # one): cached machine code is fresh only while they are unchanged too
            return (super().get_source_stamp(), _solver_kernels())

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not _ours(py_file):
                return None  # another package's function: numba's own locators decide
            root = cache_dir()
            if root is None:
                return None
            locator = cls(py_func, py_file, root)
            try:
                locator.ensure_cache_path()
            except OSError:
                return None
            return locator

    impl._locator_classes.insert(0, ThrustallocCacheLocator)
    _LOCATOR.append(ThrustallocCacheLocator)
    return True


def njit(*, cache: bool = True, **options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``, cached in :func:`cache_dir` (or not cached at all).

    Parameters
    ----------
    cache : bool
        Cache the machine code when :func:`cache_dir` has a folder and the function
        is one of this package's (False: never).
    **options
        Passed to :func:`numba.njit` (``nogil``, ...).

    Returns
    -------
    callable
        A decorator.

    Examples
    --------
    >>> from thrustalloc.solvers.jitcache import njit
    >>> @njit()
    ... def twice(x):
    ...     return 2.0 * x
    >>> twice(1.5)
    3.0
    """
    import numba

    located = _install_locator()

    def decorate(func: Callable[..., Any]) -> Any:
        # only this package's kernels are cached (the locator knows no other file)
        ours = located and cache and _ours(func.__code__.co_filename)
        ours = ours and cache_dir() is not None
        return numba.njit(cache=ours, **options)(func)

    return decorate


_DONE: set[str] = set()


def _stamp(label: str, source: str) -> Path | None:
    root = cache_dir()
    if root is None:
        return None
    import numba

    h = hashlib.sha256(Path(source).read_bytes())
    h.update(f"{numba.__version__} {sys.version} {platform.machine()}".encode())
    return root / f"compiled-{label}-{h.hexdigest()[:16]}"


@contextlib.contextmanager
def compile_notice(label: str, source: str, what: str, seconds: float) -> Iterator[None]:
    """Say on a terminal, in one line on standard error, that a compile starts.

    The line is written when this kernel has not been compiled and cached yet for
    this source, numba and Python (a stamp in :func:`cache_dir` records a compile
    that finished), or every time when nothing is cached; never when standard error
    is not a terminal.

    Parameters
    ----------
    label : str
        Name of the stamp, one per group of functions compiled together.
    source : str
        The kernel's source file (its content is part of the stamp).
    what : str
        What is compiled, for the message ("the LP simplex kernel").
    seconds : float
        About how long the compile takes (measured on a 2-core machine).

    Yields
    ------
    None
        The compile runs in the ``with`` block.

    Examples
    --------
    >>> from thrustalloc.solvers.jitcache import compile_notice
    >>> with compile_notice("example", __file__, "nothing", 0.0):
    ...     pass
    """
    if label in _DONE:  # compiled or loaded earlier in this process
        yield
        return
    stamp = _stamp(label, source)
    if (stamp is None or not stamp.exists()) and sys.stderr is not None and sys.stderr.isatty():
        when = (
            f"once: cached in {stamp.parent}"
            if stamp
            else f"in every process: no writable cache folder, set {ENV}"
        )
        print(
            f"thrustalloc: compiling {what} with numba, about {seconds:.0f} s ({when})",
            file=sys.stderr,
            flush=True,
        )
    yield
    _DONE.add(label)
    if stamp is not None and not stamp.exists():
        with contextlib.suppress(OSError):
            stamp.touch()

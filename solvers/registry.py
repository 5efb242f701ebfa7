"""The registry of solver backends by name.

Each backend module registers its backends when it is imported (:func:`register`);
the package imports them in the documented order (see :mod:`thrustalloc.solvers`), so
:func:`all_backends` and :func:`available_backends` list them in that order. Backend
modules that look others up (a fallback backend) import this module, never the package.

Examples
--------
>>> from thrustalloc.solvers.registry import get_backend
>>> get_backend("highs").name
'highs'
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from thrustalloc.errors import BackendNotFound

from .base import Backend
from .problems import LP, QP, Solution

__all__ = ["all_backends", "available_backends", "get_backend", "register", "register_family"]

_REGISTRY: dict[str, Backend] = {}
#: name prefix -> resolver of names outside the registry (``cvxpy:<SOLVER>``)
_FAMILIES: dict[str, Callable[[str], Backend | None]] = {}
_AVAILABLE: list[Backend] | None = None


def register(*backends: Backend) -> None:
    """Add backends to the registry, after those registered before.

    Parameters
    ----------
    *backends : Backend
        Backends with distinct names.

    Raises
    ------
    ValueError
        A name that is empty or already registered.

    Examples
    --------
    >>> from thrustalloc.solvers.registry import register
    >>> from thrustalloc.solvers.highs_ import HighsBackend
    >>> register(HighsBackend())
    Traceback (most recent call last):
    ...
    ValueError: solver backend name 'highs' is empty or already registered
    """
    global _AVAILABLE
    for backend in backends:
        if not backend.name or backend.name in _REGISTRY:
            raise ValueError(
                f"solver backend name {backend.name!r} is empty or already registered"
            )
        _REGISTRY[backend.name] = backend
    _AVAILABLE = None  # probed again on the next call


def register_family(prefix: str, resolve: Callable[[str], Backend | None]) -> None:
    """Let :func:`get_backend` find names ``prefix + rest`` outside the registry.

    Parameters
    ----------
    prefix : str
        Such as ``"cvxpy:"``.
    resolve : callable
        ``resolve(rest)`` returns a backend for the name, or None when there is none.

    Examples
    --------
    >>> from thrustalloc.solvers.registry import get_backend
    >>> get_backend("cvxpy:CLARABEL").name  # in the registry; other solvers via cvxpy
    'cvxpy:CLARABEL'
    """
    _FAMILIES[prefix] = resolve


def all_backends() -> list[Backend]:
    """Return every known backend, installed or not, in the documented order.

    Returns
    -------
    list of Backend
        See :mod:`thrustalloc.solvers` for the order.

    Examples
    --------
    >>> from thrustalloc.solvers import all_backends
    >>> all_backends()[0].name
    'simplex'
    """
    return list(_REGISTRY.values())


def available_backends(kind: str | None = None, *, exact: bool | None = None) -> list[str]:
    """Return the names of the installed backends, in the documented order.

    Probing uses ``find_spec`` only (no solver is imported) and is done once, then
    cached for the life of the process.

    Parameters
    ----------
    kind : {"lp", "qp"}, optional
        Keep only backends solving this problem kind.
    exact : bool, optional
        With ``kind``: keep only the backends exact (True) or approximate (False) for
        that kind (see :attr:`Backend.approximate`; ``thrustalloc backends`` prints
        the labels).

    Returns
    -------
    list of str
        Backend names, for :func:`get_backend`.

    Raises
    ------
    ValueError
        An unknown ``kind``, or ``exact`` without a ``kind``.

    Examples
    --------
    >>> from thrustalloc.solvers import available_backends
    >>> available_backends("lp", exact=True)[:2]
    ['simplex', 'highs']
    """
    global _AVAILABLE
    if kind is not None and kind not in ("lp", "qp"):
        raise ValueError(f"kind must be 'lp', 'qp' or None, not {kind!r}")
    if exact is not None and kind is None:
        raise ValueError("exact= needs a kind ('lp' or 'qp')")
    if _AVAILABLE is None:
        _AVAILABLE = [b for b in _REGISTRY.values() if b.available()]
    return [
        b.name
        for b in _AVAILABLE
        if (kind is None or kind in b.kinds) and (exact is None or exact != b.is_approximate(kind))  # type: ignore[arg-type]
    ]


def get_backend(name: str) -> Backend:
    """Return the backend called ``name``.

    Parameters
    ----------
    name : str
        A name from :func:`all_backends` (``"daqp"``, ``"cvxpy:CLARABEL"``, ...).

    Returns
    -------
    Backend
        The backend, known to be installed.

    Raises
    ------
    BackendNotFound
        Unknown name (the message lists the valid ones), or a known backend that is
        not installed (the message gives the pip command that installs it).

    Examples
    --------
    >>> from thrustalloc.solvers import get_backend
    >>> get_backend("daqp").kinds == {"lp", "qp"}
    True
    """
    backend = _REGISTRY.get(name)
    if backend is None:
        for prefix, resolve in _FAMILIES.items():
            if name.startswith(prefix):
                backend = resolve(name[len(prefix) :])
                break
    if backend is None:
        raise BackendNotFound(
            f"unknown solver backend {name!r}; known backends: {', '.join(_REGISTRY)}"
        )
    if not backend.available():
        raise BackendNotFound(
            f"solver backend {name!r} is not installed; install it with: {backend.install}"
        )
    return backend


def solve(problem: LP | QP, backend: str, **settings: Any) -> Solution:
    """Prepare and solve a problem once (deprecated).

    .. deprecated::
        Use ``get_backend(backend).prepare(problem, **settings).solve()``; this
        function goes in the next release.

    Parameters
    ----------
    problem : LP or QP
        The problem.
    backend : str
        Backend name.
    **settings
        Backend settings overriding its defaults.

    Returns
    -------
    Solution
        The solution.

    Examples
    --------
    >>> import warnings
    >>> from thrustalloc.solvers import LP
    >>> from thrustalloc.solvers.registry import solve
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", DeprecationWarning)
    ...     float(solve(LP([1.0], A_eq=[[1.0]], b_eq=[0.5], lb=[0], ub=[1]), "highs").x[0])
    0.5
    """
    warnings.warn(
        "thrustalloc.solvers.solve is deprecated and goes in the next release; use "
        "get_backend(backend).prepare(problem, **settings).solve()",
        DeprecationWarning,
        stacklevel=2,
    )
    return get_backend(backend).prepare(problem, **settings).solve()

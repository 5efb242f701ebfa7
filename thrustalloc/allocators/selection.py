"""Which allocators a study runs, and the options of each: checked once, here.

:func:`allocator_names` turns what a caller gave (a name, a list, nothing) into the
names to run; :func:`options_for` merges and checks the options of each with
``check_options``. :func:`~thrustalloc.compare`,
:func:`~thrustalloc.sim.simulate`, :func:`~thrustalloc.sim.campaign`, scenario files
and the command line use these two, so a mistake gives the same
:class:`~thrustalloc.errors.OptionError` wherever it is made.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from thrustalloc.allocators.base import available_allocators, get_allocator_class
from thrustalloc.allocators.options import check_options
from thrustalloc.errors import OptionError

__all__ = ["allocator_names", "options_for"]

Options = Mapping[str, Mapping[str, Any]]


def allocator_names(
    names: Iterable[str] | str | None,
    default: Iterable[str] | None = None,
    *,
    where: str | None = None,
) -> tuple[str, ...]:
    """The allocators to run: ``names``, else ``default``, else every registered one.

    Parameters
    ----------
    names : str or iterable of str or None
        One name, several, or None for the default.
    default : iterable of str, optional
        The names when ``names`` is None (a scenario's list, say); None or empty for
        every registered allocator.
    where : str, optional
        Start of the message (a command-line flag, a table of a file).

    Returns
    -------
    tuple of str
        The names, in the order given.

    Raises
    ------
    OptionError
        An empty list, an unknown name (the message lists the registered ones) or a
        name given twice.

    Examples
    --------
    >>> allocator_names("lp")
    ('lp',)
    >>> allocator_names(None, default=["qp", "lp"])
    ('qp', 'lp')
    >>> allocator_names(["lp", "lp"], where="--allocators")
    Traceback (most recent call last):
    ...
    thrustalloc.errors.OptionError: --allocators: allocator 'lp' given twice
    """
    prefix = f"{where}: " if where else ""
    if names is None:
        chosen = tuple(default or ()) or tuple(available_allocators())
    elif isinstance(names, str):
        chosen = (names,)
    else:
        chosen = tuple(names)
    if not chosen:
        raise OptionError(
            f"{prefix}no allocator given; available: {', '.join(available_allocators())}"
        )
    seen: set[str] = set()
    for name in chosen:
        try:
            get_allocator_class(name)
        except OptionError as exc:
            if not prefix:
                raise
            raise OptionError(f"{prefix}{exc}") from None
        if name in seen:
            raise OptionError(f"{prefix}allocator {name!r} given twice")
        seen.add(name)
    return chosen


def options_for(
    names: Iterable[str],
    options: Options | None = None,
    *,
    backend: str | None = None,
    base: Options | None = None,
    verb: str = "run",
) -> dict[str, dict[str, Any]]:
    """The checked options of each allocator in ``names``.

    Parameters
    ----------
    names : iterable of str
        Allocators to run (checked by :func:`allocator_names`).
    options : mapping of str to mapping, optional
        Options given by the caller, by allocator name; each must be run.
    backend : str, optional
        Solver backend for every allocator that has a ``backend`` option and was not
        given one; checked to exist first.
    base : mapping of str to mapping, optional
        Options underneath ``options`` (a scenario's own); may name allocators that
        are not run.
    verb : str
        The word of the message for options of an allocator not run (``"run"``,
        ``"compared"``).

    Returns
    -------
    dict of str to dict
        Options per allocator name, for each of ``names``.

    Raises
    ------
    OptionError
        Options for an allocator not run, or an option an allocator does not have
        (``check_options``).
    BackendNotFound
        An unknown or missing backend (the message lists the known ones).

    Examples
    --------
    >>> options_for(["pinv", "lp"], {"pinv": {"subset_size": 7}}, backend="highs")
    {'pinv': {'subset_size': 7}, 'lp': {'backend': 'highs'}}
    """
    names = tuple(names)
    given = options or {}
    extra = [k for k in given if k not in names]
    if extra:
        raise OptionError(
            f"options given for {', '.join(map(repr, extra))}, which is not {verb}; "
            f"{verb}: {', '.join(names)}"
        )
    if backend is not None:
        from thrustalloc.solvers import get_backend

        get_backend(backend)  # unknown or missing -> BackendNotFound naming the valid ones
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        cls = get_allocator_class(name)
        merged = {**(base or {}).get(name, {}), **given.get(name, {})}
        opts = check_options(cls, merged)
        if backend is not None and "backend" in cls.option_names():
            opts.setdefault("backend", backend)
        out[name] = opts
    return out

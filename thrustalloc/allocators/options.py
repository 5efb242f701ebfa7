"""The one check of the options given to an allocator: :func:`check_options`.

Every allocator declares its options as the keyword-only parameters of its
``__init__`` (read by ``option_names()``). The library's :func:`~thrustalloc.allocator`,
:func:`~thrustalloc.compare`, :func:`~thrustalloc.sim.simulate`, scenario files and the
command line all pass the options they were given through :func:`check_options`, so
the same mistake gives the same :class:`~thrustalloc.errors.OptionError` with the same
words wherever it is made. The lists of allocators and of options per allocator are
checked by :mod:`thrustalloc.allocators.selection`, which uses this check.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any, Protocol

from thrustalloc.errors import OptionError

__all__ = ["HasOptions", "caller_stacklevel", "check_options"]


def caller_stacklevel() -> int:
    """The ``stacklevel``, for the function calling this, of the first caller outside thrustalloc.

    A warning from an allocator's ``__init__`` then names the user's line, whether the
    allocator was built directly, by :func:`~thrustalloc.allocator` or through a
    wrapper.

    Examples
    --------
    >>> import warnings
    >>> def deprecated_here():
    ...     warnings.warn("old", DeprecationWarning, stacklevel=caller_stacklevel())
    >>> caller_stacklevel() >= 1
    True
    """
    frame = inspect.currentframe()
    level = 0
    while frame is not None and frame.f_globals.get("__name__", "").startswith("thrustalloc"):
        frame = frame.f_back
        level += 1
    return level


class HasOptions(Protocol):
    """What :func:`check_options` reads of an allocator class."""

    name: str

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """Names of the keyword-only options of ``__init__``."""
        ...  # pragma: no cover - a protocol


def check_options(
    cls: HasOptions, options: Mapping[str, Any], *, where: str | None = None
) -> dict[str, Any]:
    """Return ``options`` as a dict if ``cls`` declares every one of them, else raise.

    Parameters
    ----------
    cls : allocator class
        A registered allocator class (``name`` and ``option_names()``).
    options : mapping of str to object
        The options given for it; values are checked by the allocator itself.
    where : str, optional
        Where the options come from, the start of the message (default: the
        allocator's name), e.g. ``"options.lp"`` for a scenario file's table. A
        reader of a file adds the file name in front.

    Returns
    -------
    dict
        A copy of ``options``.

    Raises
    ------
    OptionError
        (also a ``TypeError``, as Python's own error for an unknown keyword) naming
        the allocator, the first unknown option and the valid ones.

    Examples
    --------
    >>> from thrustalloc.allocators import get_allocator_class
    >>> check_options(get_allocator_class("pinv"), {"subset_size": 7})
    {'subset_size': 7}
    >>> check_options(get_allocator_class("pinv"), {"subset_sise": 7})
    Traceback (most recent call last):
    ...
    thrustalloc.errors.OptionError: pinv: unknown option 'subset_sise'; its options are: subset, subset_size
    """  # noqa: E501
    valid = cls.option_names()
    renamed = getattr(cls, "renamed_options", {})  # former names, still taken (deprecated)
    for key in options:
        if key not in valid and key not in renamed:
            raise OptionError(
                f"{where or cls.name}: unknown option {key!r}; its options are: "
                f"{', '.join(valid) if valid else '(none)'}"
            )
    return dict(options)

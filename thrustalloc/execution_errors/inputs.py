"""The inputs of the execution-error studies: demands, and allocators built and labelled."""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc.allocators import Allocator, allocator, available_allocators
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import DemandError, OptionError
from thrustalloc.files import Demands
from thrustalloc.numeric import real_array

__all__ = ["allocator_label", "as_demands", "labelled_allocators"]

FloatArray = NDArray[np.float64]


def as_demands(demands: Demands | ArrayLike) -> tuple[list[str], FloatArray]:
    """Names and wrenches of demands given as :class:`~thrustalloc.files.Demands` or an array.

    Parameters
    ----------
    demands : Demands or array_like, shape (k, 6) or (6,)
        Demanded wrenches ``[Tx, Ty, Tz, Fx, Fy, Fz]``.

    Returns
    -------
    names : list of str
        The file's names, or ``demand1``, ``demand2``, ... for an array.
    wrenches : ndarray, shape (k, 6)

    Raises
    ------
    DemandError
        For an array of another shape, or no demand.

    Examples
    --------
    >>> names, w = as_demands([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    >>> names, w.shape
    (['demand1'], (1, 6))
    """
    if isinstance(demands, Demands):
        return list(demands.names), np.asarray(demands.wrenches, dtype=float)
    w = real_array(demands, "demands", DemandError)
    if w.ndim == 1:
        w = w[None, :]
    if w.ndim != 2 or w.shape[1] != 6 or w.shape[0] == 0:
        raise DemandError(f"demands: expected shape (k, 6) or (6,), found {w.shape}")
    return [f"demand{i + 1}" for i in range(len(w))], w


def labelled_allocators(
    config: ThrusterConfig, allocators: Sequence[str | Allocator] | None
) -> list[tuple[str, Allocator]]:
    """The allocators of a study, built for ``config``, each with the label its records show.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    allocators : sequence of str or Allocator, optional
        Registered names (built with their default options, labelled by name) or
        allocators already built for ``config`` (labelled by :func:`allocator_label`).
        Default: every registered allocator.

    Returns
    -------
    list of (str, Allocator)
        In the order given.

    Raises
    ------
    OptionError
        For an allocator built for another layout, or an unknown name.
    """
    built: list[tuple[str, Allocator]] = []
    for a in available_allocators() if allocators is None else allocators:
        if isinstance(a, Allocator):
            if a.config is not config:
                raise OptionError(f"allocator {a!r}: built for another layout")
            built.append((allocator_label(a), a))
        else:
            built.append((a, allocator(a, config)))
    return built


def allocator_label(a: Allocator) -> str:
    """The allocator's name, with the options that differ from their defaults.

    Parameters
    ----------
    a : Allocator
        A built allocator.

    Returns
    -------
    str
        ``name`` or ``name(option=value, ...)``; options left empty are not shown.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> allocator_label(ta.allocator("pinv", config))
    'pinv'
    >>> allocator_label(ta.allocator("pinv", config, subset=[0, 1, 2, 4, 8, 9, 10]))
    'pinv(subset=(0, 1, 2, 4, 8, 9, 10))'
    """
    params = inspect.signature(type(a).__init__).parameters
    changed = {
        k: v
        for k, v in a.options.items()
        if k in params and not _same(params[k].default, v) and not _empty(v)
    }
    if not changed:
        return a.name
    return f"{a.name}({', '.join(f'{k}={v!r}' for k, v in changed.items())})"


def _empty(value: Any) -> bool:
    return value is None or (
        hasattr(value, "__len__") and not isinstance(value, str) and len(value) == 0
    )


def _same(default: Any, value: Any) -> bool:
    try:
        return bool(default is value or default == value)
    except (TypeError, ValueError):  # e.g. arrays
        return False

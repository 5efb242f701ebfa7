"""Progress bars of long work: a ``tqdm`` bar on standard error, only where one is seen.

:func:`progress_bar` shows a bar with an estimate of the time left when asked to
(``progress=True``), or by default (``progress=None``) when standard error is a
terminal and the work lasts longer than :data:`PROGRESS_DELAY` seconds;
:mod:`thrustalloc.parallel` and the studies use it.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["PROGRESS_DELAY", "progress_bar"]

#: Seconds of work before a progress bar appears (short analyses stay silent).
PROGRESS_DELAY = 2.0


def progress_bar(
    total: int | None, desc: str = "", *, progress: bool | None = None, unit: str = "it"
) -> Any:
    """A ``tqdm`` bar on standard error (disabled unless ``progress`` or a terminal).

    ``progress=None`` shows it only when standard error is a terminal, after
    :data:`PROGRESS_DELAY` seconds.

    Examples
    --------
    >>> from thrustalloc.parallel import progress_bar
    >>> bar = progress_bar(3, "chunks", progress=False)  # off: nothing is drawn
    >>> bar.disable, bar.total
    (True, 3)
    >>> bar.close()
    """
    from tqdm.auto import tqdm

    enabled = _stderr_is_tty() if progress is None else bool(progress)
    return tqdm(
        total=total,
        desc=desc or None,
        unit=unit,
        unit_scale=True,
        file=sys.stderr,
        disable=not enabled,
        delay=PROGRESS_DELAY if progress is None else 0.0,
        leave=False,
        dynamic_ncols=True,
    )


def _stderr_is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False

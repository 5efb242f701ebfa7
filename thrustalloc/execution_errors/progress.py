"""The progress line of the execution-error studies."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["ProgressLine"]


class ProgressLine:
    """A one-line progress indicator on stderr (no dependency).

    Parameters
    ----------
    total : int
        Steps to come.
    label : str
        Shown before the bar.
    enabled : bool
        Write anything at all (nothing either when ``total`` is 0).
    stream : text file, optional
        Where to write (default: ``sys.stderr``).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> bar = ProgressLine(2, "runs", True, out)
    >>> bar.step("one"); bar.step("two")
    >>> out.getvalue().splitlines()[-1].split()[:3]
    ['runs', '[########################]', '2/2']
    """

    def __init__(self, total: int, label: str, enabled: bool, stream: TextIO | None = None):
        self.total, self.label, self.enabled = total, label, enabled and total > 0
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0

    def step(self, what: str = "") -> None:
        """One step done; ``what`` names it on the line."""
        self.done += 1
        if not self.enabled:
            return
        width = 24
        filled = int(width * self.done / self.total)
        bar = "#" * filled + "." * (width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {what[:40]:<40}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()

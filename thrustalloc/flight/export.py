"""``export_c``: write the C pair of a layout's lp allocator to a folder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from numpy.typing import ArrayLike

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError
from thrustalloc.flight.generate import flight_data, valid_prefix
from thrustalloc.flight.render import render

__all__ = ["FlightSource", "export_c"]


@dataclass(frozen=True)
class FlightSource:
    """The files :func:`export_c` wrote.

    Attributes
    ----------
    header, source : Path
        ``prefix.h`` and ``prefix.c``.
    prefix : str
        The prefix of every C name.
    n : int
        Thrusters (``PREFIX_N``).

    Examples
    --------
    >>> import tempfile
    >>> import thrustalloc as ta
    >>> src = ta.export_c(ta.load_config("paper16"), tempfile.mkdtemp(), "gnc")
    >>> src.prefix, src.n, src.header.suffix
    ('gnc', 16, '.h')
    """

    header: Path
    source: Path
    prefix: str
    n: int


def _out_dir(out: str | Path) -> Path:
    try:
        folder = Path(out)
    except TypeError:
        raise OptionError(f"out: expected a folder path, found {out!r}") from None
    if not str(out).strip():
        raise OptionError("out: empty folder name; give the folder to write the C files to")
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"out {folder}: is a file, not a folder; give a folder for the C files")
    if not folder.exists():
        if not folder.parent.is_dir():
            raise OptionError(
                f"out {folder}: its parent folder {folder.parent} does not exist; create it first"
            )
        try:
            folder.mkdir()
        except OSError as exc:
            raise OptionError(f"out {folder}: cannot create it ({exc.strerror})") from None
    return folder


def export_c(
    config: ThrusterConfig,
    out: str | Path,
    prefix: str = "thrustalloc_lp",
    *,
    weights: ArrayLike | None = None,
    length: float | None = None,
    max_rate: ArrayLike | None = None,
    dt: float | None = None,
) -> FlightSource:
    r"""Write ``prefix.h`` and ``prefix.c``: the lp allocator of ``config`` as C99.

    The pair is the library's ``lp`` allocator as it runs by default (the bounded dual
    simplex warm-started from the previous basis, every phase: least fuel, nearest
    attainable wrench then least fuel at that error, huge demands; the library's
    verdict before every status; per-cycle limits and the rate limit), with the
    layout as ``static const`` data. It needs only ``<math.h>`` and ``<string.h>``,
    allocates nothing, and keeps every state in a caller-owned struct.

    Parameters
    ----------
    config : ThrusterConfig
        The layout.
    out : str or Path
        Folder to write to (created when its parent exists; files are overwritten).
    prefix : str, default "thrustalloc_lp"
        Lower-case C identifier naming the files, the functions (``prefix_allocate``)
        and the macros (``PREFIX_N``).
    weights, length, max_rate, dt
        The options of :class:`~thrustalloc.allocators.lp.LpAllocator` of the same
        names.

    Returns
    -------
    FlightSource
        The paths written.

    Raises
    ------
    OptionError
        A bad prefix, folder or option.
    ConfigError
        A layout whose ``D`` has rank below 6.

    Examples
    --------
    >>> import tempfile
    >>> import thrustalloc as ta
    >>> folder = tempfile.mkdtemp()
    >>> src = ta.export_c(ta.load_config("paper16"), folder, prefix="adcs")
    >>> src.header.name, src.source.name, src.n
    ('adcs.h', 'adcs.c', 16)
    >>> "int adcs_allocate(adcs_state *s" in src.header.read_text()
    True
    """
    prefix = valid_prefix(prefix)
    data = flight_data(config, weights=weights, length=length, max_rate=max_rate, dt=dt)
    header, source = render(data, prefix)
    folder = _out_dir(out)
    h, c = folder / f"{prefix}.h", folder / f"{prefix}.c"
    try:
        h.write_text(header)
        c.write_text(source)
    except OSError as exc:
        raise OptionError(f"out {folder}: cannot write the C files ({exc.strerror})") from None
    return FlightSource(h, c, prefix, config.n)

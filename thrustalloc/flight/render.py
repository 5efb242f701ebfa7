"""The C source of a layout's lp allocator: the templates filled with its numbers.

:func:`render` fills the templates in ``templates/`` with a
:class:`~thrustalloc.flight.generate.FlightData`; every double is written with
``%.17g`` (:func:`c_double`), so the C constants are the Python values bit for bit.
"""

from __future__ import annotations

import hashlib
import math
import textwrap
from importlib import metadata, resources
from typing import Any

import numpy as np

from thrustalloc.flight.generate import ITERATION_BOUND, FlightData, FloatArray, valid_prefix

__all__ = [
    "c_double",
    "data_source",
    "int_kind",
    "package_version",
    "render",
    "simplex_source",
    "template",
]


def c_double(v: float) -> str:
    """A double as C source that reads back to the same bits (``%.17g``, ``INFINITY``).

    Examples
    --------
    >>> c_double(0.1), c_double(2.0), c_double(float("inf"))
    ('0.10000000000000001', '2.0', 'INFINITY')
    """
    if not math.isfinite(v):
        if math.isnan(v):
            raise ValueError("NaN has no place in the flight data")
        return "INFINITY" if v > 0 else "-INFINITY"
    text = f"{v:.17g}"
    return text if any(ch in text for ch in ".en") else text + ".0"


def _block(name: str, values: Any, kind: str = "double", per_line: int = 4) -> str:
    items = [c_double(float(v)) if kind == "double" else str(int(v)) for v in values]
    lines = [
        "    " + ", ".join(items[k : k + per_line]) + "," for k in range(0, len(items), per_line)
    ]
    body = "\n".join(lines)
    return f"static const {kind} {name}[{len(items)}] = {{\n{body}\n}};\n"


def int_kind(values: Any) -> str:
    """The smallest C type that holds every value (``unsigned char``, ``short`` or ``int``).

    The values are offsets and column numbers, never negative.

    Examples
    --------
    >>> int_kind([0, 255]), int_kind([256]), int_kind([40000])
    ('unsigned char', 'short', 'int')
    """
    top = max([0, *(int(v) for v in values)])
    return "unsigned char" if top < 256 else ("short" if top < 32768 else "int")


def template(name: str) -> str:
    """The text of ``templates/name`` (a file of this package)."""
    return resources.files("thrustalloc.flight").joinpath("templates", name).read_text()


def _comment(text: str) -> str:
    """``text`` made safe inside a C block comment."""
    return text.replace("*/", "* /").replace("/*", "/ *")


def _wrapped(text: str) -> str:
    """``text`` for a block comment, in lines of at most 88 characters."""
    lines = textwrap.wrap(_comment(text), 84, break_on_hyphens=False)
    return "\n * ".join(lines)


def data_source(data: FlightData) -> str:
    """The ``static const`` data block of the C file (and its digest line)."""
    parts = [_block(k, v) for k, v in data.arrays.items()]
    parts += [_block(f"COLD{k}", c, "int", 8) for k, c in enumerate(data.cold)]
    # C has no empty arrays: an empty list gets one unused 0 (its offsets say empty)
    parts += [_block(k, v if len(v) else [0], int_kind(v), 8) for k, v in data.tables.items()]
    s = data.scalars
    defines = [
        f"#define TIGHT_TOL {c_double(s['TIGHT_TOL'])}",
        f"#define F_REF {c_double(s['F_REF'])}",
        f"#define ERROR_RTOL {c_double(s['ERROR_RTOL'])}",
        f"#define ERROR_ATOL {c_double(s['ERROR_ATOL'])}",
        f"#define CERT_RTOL {c_double(s['CERT_RTOL'])}",
        f"#define SAT_RTOL {c_double(s['SAT_RTOL'])}",
        f"#define FAR_FACTOR {c_double(s['FAR_FACTOR'])}",
    ]
    return "\n".join(defines) + "\n\n" + "\n".join(parts)


def package_version() -> str:
    """The installed thrustalloc version (written in the generated header)."""
    try:
        return metadata.version("thrustalloc")
    except metadata.PackageNotFoundError:  # pragma: no cover - always installed
        return "unknown"


def simplex_source(k: int, m: int, cost: FloatArray, table: bool = False) -> str:
    """The simplex of LP ``k`` (``m`` rows, costs ``cost``) with its sizes as constants.

    With ``table``, the LP's start-basis table is tested on a start its previous
    basis does not settle (``start_pickk``; the data block holds the table).

    Examples
    --------
    >>> "static int simplex1(" in simplex_source(1, 6, np.ones(28))
    True
    """
    n = len(cost)
    cmax = max([1.0, *np.abs(cost).tolist()])
    alpha = "0.0"
    for i in range(m):
        alpha = f"({alpha} + rho[{i}] * KR[{i} * KNP + j])"
    ksum = "0.0"
    for i in range(m):
        ksum = f"({ksum} + E({i}))"
    ksubs = "(c)"
    for i in range(m):
        ksubs = f"({ksubs} - E({i}))"
    fields = {
        "@KSUM@": ksum,
        "@KSUBS@": ksubs,
        "@KFOR@": "; ".join(f"E({i})" for i in range(m)),
        "@k@": k,
        "@KM@": m,
        "@KN@": n,
        "@KNP@": n + n % 2,
        "@KCMAX@": c_double(cmax),
        "@KSTART@": int(table),
        "@ALPHA@": alpha[1:-1],
    }
    text = template("simplex.c.in")
    for key, value in fields.items():
        text = text.replace(key, str(value))
    return text


def render(data: FlightData, prefix: str, version: str | None = None) -> tuple[str, str]:
    """The header and the C source for ``data``, with names ``prefix_*``.

    Parameters
    ----------
    data : FlightData
        From :func:`flight_data`.
    prefix : str
        Lower-case C identifier (see :func:`valid_prefix`).
    version : str, optional
        The version written in the header (default :func:`package_version`).

    Returns
    -------
    header, source : str

    Examples
    --------
    >>> import thrustalloc as ta
    >>> from thrustalloc.flight.generate import flight_data
    >>> header, source = render(flight_data(ta.load_config("paper16")), "adcs")
    >>> "#define ADCS_N 16" in header, "int adcs_allocate(" in source
    (True, True)
    """
    prefix = valid_prefix(prefix)
    version = package_version() if version is None else version
    block = data_source(data)
    digest = hashlib.sha256(block.encode()).hexdigest()[:16]
    a, b = ITERATION_BOUND
    s = data.scalars
    names = ", ".join(data.config.names)
    fields = {
        "@LAYOUT@": f"sha256:{digest}",
        "@VERSION@": version,
        "@OPTIONS@": _wrapped(", ".join(f"{k}={v!r}" for k, v in data.options.items())),
        "@LENGTH@": f"{s['LENGTH']:.9g}",
        "@LIMIT_RTOL@": f"{s['LIMIT_RTOL']:g}",
        "@NAMES@": _wrapped(names),
        "@N@": str(data.config.n),
        "@ITER_A@": str(a),
        "@ITER_B@": str(b),
        "@RATE@": "1" if data.rate_limited else "0",
        "@HUGE@": c_double(s["HUGE"]),
        "@WRENCH_TOL@": c_double(s["WRENCH_TOL"]),
    }
    header = template("lp.h.in")
    for key, value in fields.items():
        header = header.replace(key, value)
    intro = (
        f"/* {prefix}.c: generated by thrustalloc {version} from the layout sha256:{digest}"
        " (see the header). Do not edit. */\n"
        "#include <math.h>\n#include <string.h>\n\n"
        f'#include "{prefix}.h"\n\n'
        f"#define NT {prefix.upper()}_N\n"
        "#define DBL_BIG 1.7976931348623157e308\n"
        f"#define WRENCH_TOL {prefix.upper()}_WRENCH_TOL\n\n"
        f"typedef {prefix}_lp LP;\ntypedef {prefix}_state WORK;\n\n"
    )
    copies = [
        simplex_source(k, m, data.arrays[f"C{k}"], f"SB{k}" in data.arrays)
        for k, m in enumerate((6, 6, 7))
    ]
    parts = [intro + block, template("kernel.c.in"), *copies, template("allocator.c.in")]
    source = "\n".join(parts)
    out = []
    for text in (header, source):
        text = text.replace("@p@", prefix).replace("@P@", prefix.upper())
        out.append(text)
    return out[0], out[1]

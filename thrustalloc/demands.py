"""Demand files and the built-in demand sets: :class:`Demands`, :func:`load_demands`.

Demand files are CSV with the named columns ``Tx,Ty,Tz,Fx,Fy,Fz`` and an optional
``name``, or JSON: a list of objects with the same keys (or ``{"demands": [...]}``).
Every problem in a file is one :class:`~thrustalloc.errors.DemandError` whose message
starts with the file name and names the row and column.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc._input import (
    MAX_DEMAND_BYTES,
    MAX_DEMANDS,
    check_name,
    load_json,
    read_text,
    resolve_path,
    short,
)
from thrustalloc.config import WRENCH_LABELS
from thrustalloc.errors import DemandError
from thrustalloc.numeric import number, real_array
from thrustalloc.validate import closest

__all__ = ["BUILTIN_DEMANDS", "Demands", "load_demands", "save_demands"]

#: Built-in demand sets: name -> file in ``thrustalloc/data``.
BUILTIN_DEMANDS = {"paper-table1": "paper-table1.csv"}


@dataclass(frozen=True, eq=False)
class Demands:
    """Named wrench demands, ordered ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N).

    Attributes
    ----------
    names : tuple of str
        One name per demand.
    wrenches : ndarray, shape (k, 6)
        Read-only.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> demands = ta.Demands(("hover", "spin"), [[0, 0, 0, 0, 0, 0.02], [0, 0, 0.01, 0, 0, 0]])
    >>> demands.names, demands.wrenches.shape, len(demands)
    (('hover', 'spin'), (2, 6), 2)
    """

    names: tuple[str, ...]
    wrenches: NDArray[np.float64]

    def __post_init__(self) -> None:
        w = real_array(self.wrenches, "demands: wrenches", DemandError)
        if w.ndim != 2 or w.shape[1] != 6 or w.shape[0] != len(self.names):
            raise DemandError(
                f"demands: expected wrenches of shape ({len(self.names)}, 6), found {w.shape}"
            )
        seen: set[str] = set()
        for k, name in enumerate(self.names):
            check_name(name, f"demands: demand #{k + 1}", DemandError)
            if name in seen:
                raise DemandError(
                    f"demands: demand name {short(name)} is used twice; names must be unique"
                )
            seen.add(name)
        w.setflags(write=False)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "wrenches", w)

    @classmethod
    def from_array(cls, wrenches: ArrayLike, names: Sequence[str] | None = None) -> Demands:
        """Demands from an array of shape (k, 6) (or one wrench), named ``demand1...``."""
        w = np.atleast_2d(real_array(wrenches, "demands: wrenches", DemandError))
        names = (
            tuple(names) if names is not None else tuple(f"demand{i + 1}" for i in range(len(w)))
        )
        return cls(names, w)

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(zip(self.names, self.wrenches))


def _demand_value(v: object, where: str) -> float:
    return number(v, where, DemandError, text=True)


def _demand_name(v: object, where: str) -> str | None:
    if v is None or v == "":
        return None
    if isinstance(v, bool) or not isinstance(v, (str, int, float)):
        raise DemandError(f"{where}: name must be text, found {short(v)}")
    return check_name(str(v), where, DemandError)


def _too_many(path: Path, count: int | str) -> DemandError:
    return DemandError(
        f"{path}: {count} demands, more than the limit of {MAX_DEMANDS} a demand file may hold"
    )


def _demand_rows(
    rows: Sequence[object],
    path: Path,
    row_offset: int,
    label: str,
    numbers: Sequence[int] | None = None,
) -> Demands:
    valid = ("name", *WRENCH_LABELS)
    names, wrenches = [], []
    if not rows:
        raise DemandError(f"{path}: no demands in the file")
    if len(rows) > MAX_DEMANDS:
        raise _too_many(path, len(rows))
    for k, row in enumerate(rows):
        number = numbers[k] if numbers is not None else k + row_offset
        where = f"{path}: {label} {number}"
        if not isinstance(row, Mapping):
            raise DemandError(f"{where}: expected an object with keys {', '.join(valid)}")
        for key in row:
            if key not in valid:
                raise DemandError(
                    f"{where}: unknown column {short(key)}; "
                    f"did you mean {closest(str(key)[:100], valid)!r}? "
                    f"(columns: {', '.join(valid)})"
                )
        missing = [c for c in WRENCH_LABELS if c not in row or row[c] in (None, "")]
        if missing:
            raise DemandError(
                f"{where}: missing column {missing[0]!r} (need {', '.join(WRENCH_LABELS)})"
            )
        wrenches.append([_demand_value(row[c], f"{where}: column {c!r}") for c in WRENCH_LABELS])
        name = _demand_name(row.get("name"), where)
        names.append(name if name is not None else f"demand{k + 1}")
    seen: dict[str, int] = {}
    for k, name in enumerate(names):
        if name in seen:
            raise DemandError(
                f"{path}: demand name {short(name)} is used twice; names must be unique"
            )
        seen[name] = k
    return Demands(tuple(names), np.array(wrenches))


def _csv_header(header: list[str], path: Path) -> list[str]:
    valid = ("name", *WRENCH_LABELS)
    columns = [h.strip() for h in header]
    for j, col in enumerate(columns):
        if not col:
            raise DemandError(
                f"{path}: header: column {j + 1} has no name (columns: {', '.join(valid)})"
            )
        if col not in valid:
            if ";" in col or "\t" in col:
                raise DemandError(
                    f"{path}: header: unknown column {short(col)}; separate the columns "
                    f"with commas (columns: {', '.join(valid)})"
                )
            raise DemandError(
                f"{path}: header: unknown column {short(col)}; did you mean "
                f"{closest(col[:100], valid)!r}? (columns: {', '.join(valid)})"
            )
        first = columns.index(col)
        if first != j:
            raise DemandError(
                f"{path}: header: column {col!r} appears twice (columns {first + 1} and {j + 1})"
            )
    missing = [c for c in WRENCH_LABELS if c not in columns]
    if missing:
        raise DemandError(
            f"{path}: header: missing column {missing[0]!r} (need {', '.join(WRENCH_LABELS)})"
        )
    return columns


def _csv_rows(text: str, path: Path) -> tuple[list[dict[str, str]], list[int]]:
    """The data rows of a demand CSV as column -> text, and their line numbers."""
    # a cheap bound first: no valid field spans lines (names cannot hold a newline)
    lines = sum(1 for line in text.splitlines() if line.strip())
    if lines - 1 > MAX_DEMANDS:
        raise _too_many(path, lines - 1)
    reader = csv.reader(io.StringIO(text))
    rows: list[dict[str, str]] = []
    numbers: list[int] = []
    columns: list[str] | None = None
    try:
        for values in reader:
            if not any(v.strip() for v in values):
                continue  # blank line
            if columns is None:
                columns = _csv_header(values, path)
                continue
            line = reader.line_num
            if len(values) > len(columns):
                raise DemandError(f"{path}: row {line}: more values than columns")
            if len(rows) >= MAX_DEMANDS:
                raise _too_many(path, len(rows) + 1)
            rows.append(dict(zip(columns, (v.strip() for v in values))))
            numbers.append(line)
    except csv.Error as exc:
        raise DemandError(
            f"{path}: line {reader.line_num}: does not parse as CSV: {short(str(exc), 80)}"
        ) from None
    if columns is None:
        raise DemandError(f"{path}: file is empty, expected a demand")
    return rows, numbers


def load_demands(name_or_path: str | Path) -> Demands:
    """Load demands by built-in name (``"paper-table1"``) or from a CSV or JSON file.

    Files above ``MAX_DEMAND_BYTES`` or with more than ``MAX_DEMANDS`` demands
    are refused, as are files that are not UTF-8 text, repeated or empty column names
    and names longer than ``MAX_NAME_LENGTH`` or with control characters.

    Raises
    ------
    DemandError
        One line with the file, row and column at fault.

    Examples
    --------
    >>> import thrustalloc as ta
    >>> demands = ta.load_demands("paper-table1")
    >>> demands.names[:2], demands.wrenches.shape
    (('demand1', 'demand2'), (5, 6))
    """
    path = resolve_path(name_or_path, BUILTIN_DEMANDS, "demand set", DemandError)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".csv"):
        raise DemandError(f"{path}: unknown demand file type {path.suffix!r}; use .csv or .json")
    text = read_text(path, "demand", DemandError, MAX_DEMAND_BYTES)
    if suffix == ".json":
        data = load_json(text, path, DemandError)
        if isinstance(data, Mapping) and set(data) == {"demands"}:
            data = data["demands"]
        if not isinstance(data, list):
            raise DemandError(
                f'{path}: expected a list of demand objects (or {{"demands": [...]}})'
            )
        return _demand_rows(data, path, 1, "demand")
    rows, numbers = _csv_rows(text, path)
    return _demand_rows(rows, path, 2, "row", numbers)


def save_demands(demands: Demands, path: str | Path) -> Path:
    """Write demands as CSV or JSON (by extension), with named columns.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import thrustalloc as ta
    >>> demands = ta.Demands.from_array([[0, 0, 0, 0.01, 0, 0]])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = ta.save_demands(demands, Path(folder) / "demands.csv")
    ...     ta.load_demands(path).wrenches.tolist()
    [[0.0, 0.0, 0.0, 0.01, 0.0, 0.0]]
    """
    path = Path(path)
    records = [
        {"name": name, **{c: float(v) for c, v in zip(WRENCH_LABELS, w)}} for name, w in demands
    ]
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(records, indent=2) + "\n", encoding="utf-8")
    elif path.suffix.lower() == ".csv":
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=["name", *WRENCH_LABELS], lineterminator="\n")
        writer.writeheader()
        writer.writerows(records)
        path.write_text(buf.getvalue(), encoding="utf-8")
    else:
        raise DemandError(f"{path}: unknown demand file type {path.suffix!r}; use .csv or .json")
    return path

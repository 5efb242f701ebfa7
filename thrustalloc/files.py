"""Layout and demand files, and the built-in data loadable by name.

Layout schema (TOML, YAML or JSON; in TOML the thrusters are ``[[thrusters]]`` tables)::

    {"thrusters": [{"name": "T1", "position": [x, y, z], "direction": [x, y, z],
                    "f_max": 0.04, "f_min": 0.0}, ...],
     "com": [0, 0, 0]}

``f_min`` (default 0) and ``com`` (default origin) are optional.

Demand files are CSV with the named columns ``Tx,Ty,Tz,Fx,Fy,Fz`` and an optional
``name``, or JSON: a list of objects with the same keys (or ``{"demands": [...]}``).

Every problem in a file is reported as one :class:`~thrustalloc.errors.ConfigError`
(layouts) or :class:`~thrustalloc.errors.DemandError` (demands) whose message starts
with the file name and names the item and field.
"""

from __future__ import annotations

import csv
import difflib
import io
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from thrustalloc._input import (
    MAX_DEMAND_BYTES,
    MAX_DEMANDS,
    MAX_LAYOUT_BYTES,
    MAX_NAME_LENGTH,
    MAX_THRUSTERS,
    _parse,
    check_name,
    load_json,
    load_yaml,
    read_text,
    short,
)
from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.errors import ConfigError, DemandError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "BUILTIN_DEMANDS",
    "BUILTIN_LAYOUTS",
    "MAX_DEMANDS",
    "MAX_DEMAND_BYTES",
    "MAX_LAYOUT_BYTES",
    "MAX_NAME_LENGTH",
    "MAX_THRUSTERS",
    "Demands",
    "load_config",
    "load_demands",
    "save_config",
    "save_demands",
]

#: Built-in layouts: name -> file in ``thrustalloc/data``.
BUILTIN_LAYOUTS = {"paper16": "paper16.toml"}
#: Built-in demand sets: name -> file in ``thrustalloc/data``.
BUILTIN_DEMANDS = {"paper-table1": "paper-table1.csv"}

_LAYOUT_SUFFIXES = {".toml": "toml", ".yaml": "yaml", ".yml": "yaml", ".json": "json"}
_TOP_KEYS = ("thrusters", "com")
_THRUSTER_KEYS = ("name", "position", "direction", "f_max", "f_min")
_REQUIRED = ("name", "position", "direction", "f_max")


# ---------------------------------------------------------------------- helpers
def _closest(key: str, valid: Sequence[str]) -> str:
    match = difflib.get_close_matches(key, valid, n=1, cutoff=0.0)
    return match[0] if match else valid[0]


def _unknown_keys(obj: Mapping[str, Any], valid: Sequence[str], where: str) -> None:
    for key in obj:
        if key not in valid:
            raise ConfigError(
                f"{where}: unknown key {short(key)}; did you mean "
                f"{_closest(str(key)[:100], valid)!r}? (valid keys: {', '.join(valid)})"
            )


def _type_name(v: object) -> str:
    return {str: "text", bool: "true/false", dict: "table", list: "list"}.get(
        type(v), type(v).__name__
    )


def _number(v: object, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: expected a number, found {_type_name(v)} {short(v)}")
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ConfigError(f"{where}: must be a finite number, found {short(v)}")
    return x


def _vector3(v: object, where: str) -> list[float]:
    if not isinstance(v, (list, tuple)):
        raise ConfigError(
            f"{where}: expected a list of 3 numbers [x, y, z], found {_type_name(v)} {short(v)}"
        )
    if len(v) != 3:
        raise ConfigError(f"{where}: expected 3 numbers [x, y, z], found {len(v)}")
    return [_number(x, f"{where}[{k}]") for k, x in enumerate(v)]


def _builtin(name: str) -> Path:
    return Path(str(resources.files("thrustalloc.data").joinpath(name)))


def _resolve(
    name_or_path: str | Path, builtins: Mapping[str, str], what: str, error: type[Exception]
) -> Path:
    if isinstance(name_or_path, str) and name_or_path in builtins:
        return _builtin(builtins[name_or_path])
    if not isinstance(name_or_path, (str, Path)):
        raise error(
            f"{what}: expected a built-in name or a file path, found "
            f"{_type_name(name_or_path)} {short(name_or_path)}"
        )
    if isinstance(name_or_path, str) and not name_or_path.strip():
        raise error(f"{what}: empty file name (built-in {what}s: {', '.join(builtins)})")
    path = Path(name_or_path)
    if any(ord(ch) < 32 or 0x7F <= ord(ch) <= 0x9F for ch in str(path)):
        raise error(f"{short(str(path))}: not a usable file name (control characters)")
    try:
        exists = path.exists()
    except (OSError, ValueError):  # e.g. a NUL in the name, a name too long
        raise error(f"{short(str(path))}: not a usable file name") from None
    if not exists:
        raise error(f"{path}: no such file (built-in {what}s: {', '.join(builtins)})")
    return path


# ---------------------------------------------------------------------- layouts
def _parse_layout(path: Path) -> Any:
    kind = _LAYOUT_SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise ConfigError(
            f"{path}: unknown layout file type {path.suffix!r}; use .toml, .yaml, .yml or .json"
        )
    text = read_text(path, "layout", ConfigError, MAX_LAYOUT_BYTES)
    if kind == "json":
        return load_json(text, path, ConfigError)
    if kind == "yaml":
        return load_yaml(text, path, ConfigError)
    return _parse(text, path, "TOML", ConfigError, tomllib.loads)


def config_from_dict(data: object) -> ThrusterConfig:
    """Validate a parsed layout (the file schema as Python objects) and build it.

    Raises
    ------
    ConfigError
        One line naming the thruster and field at fault.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"layout: expected a table with key 'thrusters', found {_type_name(data)}"
        )
    _unknown_keys(data, _TOP_KEYS, "layout")
    if "thrusters" not in data:
        raise ConfigError("layout: missing key 'thrusters' (a list of thruster tables)")
    items = data["thrusters"]
    if not isinstance(items, list):
        raise ConfigError(
            f"thrusters: expected a list of thruster tables, found {_type_name(items)}"
        )
    if not items:
        raise ConfigError("thrusters: the list is empty; give at least one thruster")
    if len(items) > MAX_THRUSTERS:
        raise ConfigError(
            f"thrusters: {len(items)} thrusters, more than the limit of {MAX_THRUSTERS} "
            "a layout file may hold"
        )
    names, pos, dirs, fmax, fmin = [], [], [], [], []
    for i, item in enumerate(items):
        label = f"thruster #{i + 1}"
        if isinstance(item, Mapping) and isinstance(item.get("name"), str) and item["name"]:
            label = f"thruster {short(item['name'])} (#{i + 1})"
        if not isinstance(item, Mapping):
            raise ConfigError(
                f"{label}: expected a table of {', '.join(_THRUSTER_KEYS)}, "
                f"found {_type_name(item)}"
            )
        _unknown_keys(item, _THRUSTER_KEYS, label)
        for key in _REQUIRED:
            if key not in item:
                raise ConfigError(f"{label}: missing field {key!r}")
        if not isinstance(item["name"], str):
            raise ConfigError(
                f"{label}: name: expected text, found {_type_name(item['name'])} "
                f"{short(item['name'])}"
            )
        names.append(check_name(item["name"], f"thruster #{i + 1}", ConfigError))
        pos.append(_vector3(item["position"], f"{label}: position"))
        dirs.append(_vector3(item["direction"], f"{label}: direction"))
        fmax.append(_number(item["f_max"], f"{label}: f_max"))
        fmin.append(_number(item.get("f_min", 0.0), f"{label}: f_min"))
    com = _vector3(data.get("com", [0.0, 0.0, 0.0]), "com")
    return ThrusterConfig(
        names=tuple(names), positions=pos, directions=dirs, f_max=fmax, f_min=fmin, com=com
    )


def config_to_dict(config: ThrusterConfig) -> dict[str, Any]:
    """The file schema of a layout, as plain Python objects."""
    return {
        "thrusters": [
            {
                "name": name,
                "position": config.positions[i].tolist(),
                "direction": config.directions[i].tolist(),
                "f_max": float(config.f_max[i]),
                "f_min": float(config.f_min[i]),
            }
            for i, name in enumerate(config.names)
        ],
        "com": config.com.tolist(),
    }


def load_config(name_or_path: str | Path) -> ThrusterConfig:
    """Load a layout by built-in name (``"paper16"``) or from a TOML/YAML/JSON file.

    Raises
    ------
    ConfigError
        With the file name, thruster and field, for any problem in the file.
    """
    path = _resolve(name_or_path, BUILTIN_LAYOUTS, "layout", ConfigError)
    data = _parse_layout(path)
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _toml_value(v: object) -> str:
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v))


def save_config(config: ThrusterConfig, path: str | Path) -> Path:
    """Write a layout to ``path``; the format follows the extension (.toml/.yaml/.json)."""
    path = Path(path)
    kind = _LAYOUT_SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise ConfigError(
            f"{path}: unknown layout file type {path.suffix!r}; use .toml, .yaml or .json"
        )
    data = config_to_dict(config)
    if kind == "json":
        text = json.dumps(data, indent=2) + "\n"
    elif kind == "yaml":
        import yaml

        text = yaml.safe_dump(data, sort_keys=False)
    else:
        lines = [f"com = {_toml_value(data['com'])}", ""]
        for t in data["thrusters"]:
            lines.append("[[thrusters]]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in t.items()]
            lines.append("")
        text = "\n".join(lines)
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------- demands
@dataclass(frozen=True, eq=False)
class Demands:
    """Named wrench demands, ordered ``[Tx, Ty, Tz, Fx, Fy, Fz]`` (N·m, N).

    Attributes
    ----------
    names : tuple of str
        One name per demand.
    wrenches : ndarray, shape (k, 6)
        Read-only.
    """

    names: tuple[str, ...]
    wrenches: NDArray[np.float64]

    def __post_init__(self) -> None:
        w = np.array(self.wrenches, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6 or w.shape[0] != len(self.names):
            raise DemandError(
                f"demands: expected wrenches of shape ({len(self.names)}, 6), found {w.shape}"
            )
        if not np.isfinite(w).all():
            raise DemandError("demands: wrenches must be finite")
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
        w = np.atleast_2d(np.asarray(wrenches, dtype=float))
        names = (
            tuple(names) if names is not None else tuple(f"demand{i + 1}" for i in range(len(w)))
        )
        return cls(names, w)

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(zip(self.names, self.wrenches))


def _demand_value(v: object, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise DemandError(f"{where}: expected a number, found {short(v)}")
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    except ValueError:
        raise DemandError(f"{where}: expected a number, found {short(v)}") from None
    if not math.isfinite(x):
        raise DemandError(f"{where}: must be a finite number, found {short(v)}")
    return x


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
                    f"did you mean {_closest(str(key)[:100], valid)!r}? "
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
                f"{_closest(col[:100], valid)!r}? (columns: {', '.join(valid)})"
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

    Files above :data:`MAX_DEMAND_BYTES` or with more than :data:`MAX_DEMANDS` demands
    are refused, as are files that are not UTF-8 text, repeated or empty column names
    and names longer than :data:`MAX_NAME_LENGTH` or with control characters.

    Raises
    ------
    DemandError
        One line with the file, row and column at fault.
    """
    path = _resolve(name_or_path, BUILTIN_DEMANDS, "demand set", DemandError)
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
    """Write demands as CSV or JSON (by extension), with named columns."""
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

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

from thrustalloc.config import WRENCH_LABELS, ThrusterConfig
from thrustalloc.errors import ConfigError, DemandError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "BUILTIN_DEMANDS",
    "BUILTIN_LAYOUTS",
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
                f"{where}: unknown key {key!r}; did you mean {_closest(str(key), valid)!r}? "
                f"(valid keys: {', '.join(valid)})"
            )


def _type_name(v: object) -> str:
    return {str: "text", bool: "true/false", dict: "table", list: "list"}.get(
        type(v), type(v).__name__
    )


def _number(v: object, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: expected a number, found {_type_name(v)} {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{where}: must be a finite number, found {v!r}")
    return float(v)


def _vector3(v: object, where: str) -> list[float]:
    if not isinstance(v, (list, tuple)):
        raise ConfigError(
            f"{where}: expected a list of 3 numbers [x, y, z], found {_type_name(v)} {v!r}"
        )
    if len(v) != 3:
        raise ConfigError(f"{where}: expected 3 numbers [x, y, z], found {len(v)}")
    return [_number(x, f"{where}[{k}]") for k, x in enumerate(v)]


def _read_text(path: Path, what: str, error: type[Exception]) -> str:
    if not path.exists():
        raise error(f"{path}: no such file")
    if path.is_dir():
        raise error(f"{path}: is a directory, expected a {what} file")
    text = path.read_text(encoding="utf-8")
    if not text.strip():
        raise error(f"{path}: file is empty, expected a {what}")
    return text


def _builtin(name: str) -> Path:
    return Path(str(resources.files("thrustalloc.data").joinpath(name)))


def _resolve(
    name_or_path: str | Path, builtins: Mapping[str, str], what: str, error: type[Exception]
) -> Path:
    if isinstance(name_or_path, str) and name_or_path in builtins:
        return _builtin(builtins[name_or_path])
    path = Path(name_or_path)
    if not path.exists():
        raise error(f"{path}: no such file (built-in {what}s: {', '.join(builtins)})")
    return path


# ---------------------------------------------------------------------- layouts
def _parse_layout(path: Path) -> Any:
    kind = _LAYOUT_SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise ConfigError(
            f"{path}: unknown layout file type {path.suffix!r}; use .toml, .yaml, .yml or .json"
        )
    text = _read_text(path, "layout", ConfigError)
    try:
        if kind == "toml":
            return tomllib.loads(text)
        if kind == "json":
            return json.loads(text)
        import yaml  # only when a YAML file is read

        return yaml.safe_load(text)
    except Exception as exc:  # every parser has its own error type
        detail = " ".join(str(exc).split())
        raise ConfigError(f"{path}: does not parse as {kind.upper()}: {detail}") from None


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
    names, pos, dirs, fmax, fmin = [], [], [], [], []
    for i, item in enumerate(items):
        label = f"thruster #{i + 1}"
        if isinstance(item, Mapping) and isinstance(item.get("name"), str) and item["name"]:
            label = f"thruster {item['name']!r} (#{i + 1})"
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
                f"{label}: name: expected text, found {_type_name(item['name'])} {item['name']!r}"
            )
        names.append(item["name"])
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
    if isinstance(v, bool):
        raise DemandError(f"{where}: expected a number, found {v!r}")
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DemandError(f"{where}: expected a number, found {v!r}") from None
    if not math.isfinite(x):
        raise DemandError(f"{where}: must be a finite number, found {v!r}")
    return x


def _demand_rows(
    rows: list[Mapping[str, Any]], path: Path, row_offset: int, label: str
) -> Demands:
    valid = ("name", *WRENCH_LABELS)
    names, wrenches = [], []
    if not rows:
        raise DemandError(f"{path}: no demands in the file")
    for k, row in enumerate(rows):
        where = f"{path}: {label} {k + row_offset}"
        if not isinstance(row, Mapping):
            raise DemandError(f"{where}: expected an object with keys {', '.join(valid)}")
        for key in row:
            if key not in valid:
                raise DemandError(
                    f"{where}: unknown column {key!r}; "
                    f"did you mean {_closest(str(key), valid)!r}? "
                    f"(columns: {', '.join(valid)})"
                )
        missing = [c for c in WRENCH_LABELS if c not in row or row[c] in (None, "")]
        if missing:
            raise DemandError(
                f"{where}: missing column {missing[0]!r} (need {', '.join(WRENCH_LABELS)})"
            )
        wrenches.append([_demand_value(row[c], f"{where}: column {c!r}") for c in WRENCH_LABELS])
        name = row.get("name")
        names.append(str(name) if name not in (None, "") else f"demand{k + 1}")
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise DemandError(
            f"{path}: demand name {sorted(dup)[0]!r} is used twice; names must be unique"
        )
    return Demands(tuple(names), np.array(wrenches))


def load_demands(name_or_path: str | Path) -> Demands:
    """Load demands by built-in name (``"paper-table1"``) or from a CSV or JSON file.

    Raises
    ------
    DemandError
        One line with the file, row and column at fault.
    """
    path = _resolve(name_or_path, BUILTIN_DEMANDS, "demand set", DemandError)
    text = _read_text(path, "demand", DemandError)
    suffix = path.suffix.lower()
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DemandError(f"{path}: does not parse as JSON: {exc}") from None
        if isinstance(data, Mapping) and set(data) == {"demands"}:
            data = data["demands"]
        if not isinstance(data, list):
            raise DemandError(
                f'{path}: expected a list of demand objects (or {{"demands": [...]}})'
            )
        return _demand_rows(data, path, 1, "demand")
    if suffix == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        header = reader.fieldnames or []
        valid = ("name", *WRENCH_LABELS)
        for col in header:
            if col.strip() not in valid:
                raise DemandError(
                    f"{path}: header: unknown column {col!r}; did you mean "
                    f"{_closest(col.strip(), valid)!r}? (columns: {', '.join(valid)})"
                )
        missing = [c for c in WRENCH_LABELS if c not in [h.strip() for h in header]]
        if missing:
            raise DemandError(
                f"{path}: header: missing column {missing[0]!r} (need {', '.join(WRENCH_LABELS)})"
            )
        rows = []
        for k, row in enumerate(reader):
            if None in row:
                raise DemandError(f"{path}: row {k + 2}: more values than columns")
            rows.append(
                {key.strip(): (v.strip() if isinstance(v, str) else v) for key, v in row.items()}
            )
        return _demand_rows(rows, path, 2, "row")
    raise DemandError(f"{path}: unknown demand file type {path.suffix!r}; use .csv or .json")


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

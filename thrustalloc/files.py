"""Layout and demand files, and the built-in data loadable by name.

Layout schema (TOML, YAML or JSON; in TOML the thrusters are ``[[thrusters]]`` tables)::

    {"thrusters": [{"name": "T1", "position": [x, y, z], "direction": [x, y, z],
                    "f_max": 0.04, "f_min": 0.0}, ...],
     "com": [0, 0, 0]}

``f_min`` (default 0) and ``com`` (default origin) are optional.

Demand files (:mod:`thrustalloc.demands`, whose names this module also offers) are CSV
with the named columns ``Tx,Ty,Tz,Fx,Fy,Fz`` and an optional ``name``, or JSON: a list
of objects with the same keys (or ``{"demands": [...]}``).

Every problem in a file is reported as one :class:`~thrustalloc.errors.ConfigError`
(layouts) or :class:`~thrustalloc.errors.DemandError` (demands) whose message starts
with the file name and names the item and field.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from thrustalloc._input import (
    MAX_DEMAND_BYTES,
    MAX_DEMANDS,
    MAX_LAYOUT_BYTES,
    MAX_NAME_LENGTH,
    MAX_THRUSTERS,
    check_name,
    load_json,
    load_yaml,
    parse_text,
    read_text,
    resolve_path,
    short,
    type_name,
)
from thrustalloc.config import ThrusterConfig
from thrustalloc.demands import BUILTIN_DEMANDS, Demands, load_demands, save_demands
from thrustalloc.errors import ConfigError
from thrustalloc.validate import number, unknown_keys, vector3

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
    "config_from_dict",
    "config_to_dict",
    "load_config",
    "load_demands",
    "save_config",
    "save_demands",
]

#: Built-in layouts: name -> file in ``thrustalloc/data``.
BUILTIN_LAYOUTS = {"paper16": "paper16.toml"}

_LAYOUT_SUFFIXES = {".toml": "toml", ".yaml": "yaml", ".yml": "yaml", ".json": "json"}
_TOP_KEYS = ("thrusters", "com")
_THRUSTER_KEYS = ("name", "position", "direction", "f_max", "f_min")
_REQUIRED = ("name", "position", "direction", "f_max")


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
    return parse_text(text, path, "TOML", ConfigError, tomllib.loads)


def config_from_dict(data: object) -> ThrusterConfig:
    """Validate a parsed layout (the file schema as Python objects) and build it.

    Raises
    ------
    ConfigError
        One line naming the thruster and field at fault.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"layout: expected a table with key 'thrusters', found {type_name(data)}"
        )
    unknown_keys(data, _TOP_KEYS, "layout")
    if "thrusters" not in data:
        raise ConfigError("layout: missing key 'thrusters' (a list of thruster tables)")
    items = data["thrusters"]
    if not isinstance(items, list):
        raise ConfigError(
            f"thrusters: expected a list of thruster tables, found {type_name(items)}"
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
                f"found {type_name(item)}"
            )
        unknown_keys(item, _THRUSTER_KEYS, label)
        for key in _REQUIRED:
            if key not in item:
                raise ConfigError(f"{label}: missing field {key!r}")
        if not isinstance(item["name"], str):
            raise ConfigError(
                f"{label}: name: expected text, found {type_name(item['name'])} "
                f"{short(item['name'])}"
            )
        names.append(check_name(item["name"], f"thruster #{i + 1}", ConfigError))
        pos.append(vector3(item["position"], f"{label}: position"))
        dirs.append(vector3(item["direction"], f"{label}: direction"))
        fmax.append(number(item["f_max"], f"{label}: f_max"))
        fmin.append(number(item.get("f_min", 0.0), f"{label}: f_min"))
    com = vector3(data.get("com", [0.0, 0.0, 0.0]), "com")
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

    Examples
    --------
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> config.n, config.names[:2]
    (16, ('T1', 'T2'))
    """
    path = resolve_path(name_or_path, BUILTIN_LAYOUTS, "layout", ConfigError)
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
    """Write a layout to ``path``; the format follows the extension (.toml/.yaml/.json).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import thrustalloc as ta
    >>> config = ta.load_config("paper16")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = ta.save_config(config, Path(folder) / "layout.toml")
    ...     ta.load_config(path).names == config.names
    True
    """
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

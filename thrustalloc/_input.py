"""Reading untrusted layout and demand files safely, and quoting values in messages.

Everything a file can do to a reader is bounded here before a parser or numpy sees
it: the file size (checked on disk and while reading), the bytes (UTF-8 text, no NUL
or other control characters), YAML anchors and aliases (refused: an alias bomb
expands to billions of nodes), nesting depth and node counts, duplicate keys
(JSON and YAML parsers would keep the last one silently), and names (length, control
characters). Every refusal is one line naming the file and what is wrong.
:func:`resolve_path` turns a built-in data name or a file name into a path.
"""

from __future__ import annotations

import codecs
import json
import os
import re
import reprlib
import stat
import unicodedata
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "MAX_DEMANDS",
    "MAX_DEMAND_BYTES",
    "MAX_LAYOUT_BYTES",
    "MAX_NAME_LENGTH",
    "MAX_NESTING",
    "MAX_SCENARIO_BYTES",
    "MAX_THRUSTERS",
    "MAX_YAML_NODES",
    "QUOTE_LIMIT",
    "check_name",
    "load_json",
    "load_yaml",
    "parse_text",
    "read_text",
    "resolve_path",
    "short",
    "type_name",
]

#: Largest layout file read, bytes (a 1,024-thruster layout takes about 100 kB).
MAX_LAYOUT_BYTES = 512 * 1024
#: Most thrusters a layout file may list.
MAX_THRUSTERS = 1024
#: Largest scenario file read, bytes (a scenario with 1,000 events takes about 100 kB).
MAX_SCENARIO_BYTES = 1024 * 1024
#: Largest demand file read, bytes.
MAX_DEMAND_BYTES = 16 * 1024 * 1024
#: Most demands (rows) a demand file may hold.
MAX_DEMANDS = 100_000
#: Longest thruster or demand name, characters.
MAX_NAME_LENGTH = 64
#: Deepest nesting of lists and tables in a layout or demand file.
MAX_NESTING = 16
#: Most YAML nodes (scalars, lists, tables) in a YAML file (a 1,024-thruster layout
#: has about 20,000).
MAX_YAML_NODES = 50_000
#: Longest quotation of a value in an error message, characters.
QUOTE_LIMIT = 40

_REPR = reprlib.Repr()
_REPR.maxstring = QUOTE_LIMIT
_REPR.maxother = QUOTE_LIMIT
_REPR.maxlong = QUOTE_LIMIT
_REPR.maxlist = _REPR.maxtuple = 6
_REPR.maxdict = 4
_REPR.maxlevel = 2

# C0 controls except tab, newline and carriage return; DEL; C1 controls
_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")
_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)
#: Characters a name may not contain: the command line separates names with commas.
NAME_FORBIDDEN = ","


def short(value: object, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` cut to about ``limit`` characters, for error messages.

    Long text keeps its start and end with ``...`` between; long lists and tables show
    their first items. The result never exceeds ``2 * limit + 20`` characters.
    """
    if isinstance(value, str) and len(value) > limit:
        head = repr(value[: limit - 8])[:-1]
        return f"{head}...' ({len(value)} characters)"
    try:
        text = _REPR.repr(value)
    except Exception:  # a broken __repr__ must not hide the real error
        text = f"<{type(value).__name__}>"
    cap = 2 * limit
    return text if len(text) <= cap else text[: cap - 3] + "..."


def type_name(v: object) -> str:
    """The word for the type of a parsed value (``text``, ``table``, ``list``...).

    Examples
    --------
    >>> type_name("x"), type_name({}), type_name(True), type_name(1.5)
    ('text', 'table', 'true/false', 'float')
    """
    return {str: "text", bool: "true/false", dict: "table", list: "list"}.get(
        type(v), type(v).__name__
    )


def resolve_path(
    name_or_path: str | Path, builtins: Mapping[str, str], what: str, error: type[Exception]
) -> Path:
    """The file of a built-in name (in ``thrustalloc/data``) or an existing file path.

    Parameters
    ----------
    name_or_path : str or Path
        A key of ``builtins`` or a file name.
    builtins : mapping of str to str
        Built-in name -> file name in ``thrustalloc/data``.
    what : str
        What the file holds, for messages (``"layout"``, ``"demand set"``).
    error : exception class
        Raised for a name that is not usable or a file that does not exist.

    Examples
    --------
    >>> resolve_path("paper16", {"paper16": "paper16.toml"}, "layout", ValueError).name
    'paper16.toml'
    """
    if isinstance(name_or_path, str) and name_or_path in builtins:
        return Path(str(resources.files("thrustalloc.data").joinpath(builtins[name_or_path])))
    if not isinstance(name_or_path, (str, Path)):
        raise error(
            f"{what}: expected a built-in name or a file path, found "
            f"{type_name(name_or_path)} {short(name_or_path)}"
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


def _size_text(n: int) -> str:
    if n >= 1024 * 1024:
        return f"{n / (1024 * 1024):.1f} MiB"
    if n >= 1024:
        return f"{n / 1024:.0f} kiB"
    return f"{n} bytes"


def _read_regular(path: Path, what: str, error: type[Exception], max_bytes: int) -> bytes:
    """At most ``max_bytes + 1`` bytes of ``path``, opened without blocking.

    The file is opened non-blocking and checked again on the open descriptor, so a
    file swapped for a FIFO or a device after the first check is refused, not waited on.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except PermissionError:
        raise error(f"{path}: cannot read: permission denied") from None
    except (OSError, ValueError) as exc:
        raise error(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise error(f"{path}: is not a regular file, expected a {what} file")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(max_bytes + 1)
    except PermissionError:
        raise error(f"{path}: cannot read: permission denied") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def read_text(
    path: Path, what: str, error: type[Exception], max_bytes: int, *, allow_empty: bool = False
) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``, or ``error``.

    Refused, each with one line naming ``path``: a missing or unreadable file, a
    directory or other non-regular file (a FIFO would block), a file above the size
    limit, UTF-16/UTF-32 text, NUL bytes (binary, or UTF-16 without a byte-order mark),
    bytes that are not UTF-8, control characters, and an empty file (unless
    ``allow_empty``). A UTF-8 byte-order mark is accepted and dropped.
    """
    try:
        st = path.stat()
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except PermissionError:
        raise error(f"{path}: cannot read: permission denied") from None
    except (OSError, ValueError) as exc:
        raise error(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a directory, expected a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: is not a regular file, expected a {what} file")
    limit_text = f"the limit for a {what} file is {_size_text(max_bytes)}"
    if st.st_size > max_bytes:
        raise error(f"{path}: file is {_size_text(st.st_size)}, too large ({limit_text})")
    data = _read_regular(path, what, error, max_bytes)
    if len(data) > max_bytes:
        raise error(f"{path}: file is too large ({limit_text})")
    for bom, name in _BOMS:
        if data.startswith(bom):
            raise error(f"{path}: is {name} text; save it as UTF-8")
    nul = data.find(b"\x00")
    if nul >= 0:
        raise error(
            f"{path}: is not a text file (NUL byte at offset {nul}: binary data, or "
            f"UTF-16 without a byte-order mark); expected a UTF-8 {what} file"
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start}); expected a UTF-8 {what} file"
        ) from None
    bad = _CONTROL.search(text)
    if bad:
        line = text.count("\n", 0, bad.start()) + 1
        raise error(
            f"{path}: line {line}: control character U+{ord(bad.group()):04X}; expected "
            f"a plain-text {what} file"
        )
    if not text.strip() and not allow_empty:
        raise error(f"{path}: file is empty, expected a {what}")
    return text


def check_name(name: object, where: str, error: type[Exception], *, what: str = "name") -> str:
    """Return ``name`` if it is usable as a thruster or demand name, else raise ``error``.

    A name is text of 1 to ``MAX_NAME_LENGTH`` characters without control or other
    invisible format characters, without leading or trailing spaces, and without a
    comma (the command line separates names with commas).
    """
    if not isinstance(name, str):
        raise error(f"{where}: {what} must be text, found {short(name)}")
    if not name.strip():
        raise error(f"{where}: {what} is empty; give each a unique name")
    if len(name) > MAX_NAME_LENGTH:
        raise error(
            f"{where}: {what} {short(name)} is too long; at most {MAX_NAME_LENGTH} characters"
        )
    for ch in name:
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
            raise error(
                f"{where}: {what} {short(name)} contains the control or invisible character "
                f"U+{ord(ch):04X}; use printable characters"
            )
    if name != name.strip():
        raise error(f"{where}: {what} {short(name)} has leading or trailing spaces")
    for ch in NAME_FORBIDDEN:
        if ch in name:
            raise error(
                f"{where}: {what} {short(name)} contains {ch!r}, which separates names "
                "on the command line; use another character"
            )
    return name


class _Refused(Exception):
    """A structural limit was hit while parsing (turned into the caller's error)."""


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"key {short(key)} appears twice in one table")
        out[key] = value
    return out


def parse_text(
    text: str, path: Path, kind: str, error: type[Exception], parse: Callable[[str], Any]
) -> Any:
    """``parse(text)``, every failure of the parser one line of ``error`` naming ``path``.

    ``kind`` names the format in the message (``"TOML"``); a structural limit hit while
    parsing (duplicate keys, too deep) is reported as such.
    """
    try:
        # JSON and TOML parsers raise RecursionError on pathological nesting (caught
        # below); YAML's depth is checked on the event stream
        return parse(text)
    except _Refused as exc:
        raise error(f"{path}: {exc}") from None
    except RecursionError:
        raise error(f"{path}: lists and tables nested too deeply") from None
    except Exception as exc:  # every parser has its own error type
        detail = " ".join(str(exc).split())
        if "nesting depth" in detail:  # PyYAML >= 6.0.4 limits the depth while scanning
            raise error(f"{path}: lists and tables nested too deeply") from None
        if len(detail) > 160:
            detail = detail[:157] + "..."
        raise error(f"{path}: does not parse as {kind}: {detail}") from None


def load_json(text: str, path: Path, error: type[Exception]) -> Any:
    """Parse JSON text, refusing duplicate keys and deep nesting."""
    return parse_text(
        text, path, "JSON", error, lambda t: json.loads(t, object_pairs_hook=_no_duplicates)
    )


def _yaml_loader() -> type:
    import yaml  # only when a YAML file is read

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class Loader(base):  # type: ignore[misc, valid-type]
        """Safe loader that refuses duplicate keys."""

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    hashed = hash(key)
                except TypeError:
                    raise _Refused(f"a table key is not text: {short(key)}") from None
                if (key, hashed) in seen:
                    raise _Refused(f"key {short(key)} appears twice in one table")
                seen.add((key, hashed))
            return super().construct_mapping(node, deep=deep)

    return Loader


def _yaml_scan(text: str, loader: type) -> None:
    """Refuse anchors, aliases, merge keys, too many nodes and deep nesting."""
    import yaml

    nodes = depth = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
            raise _Refused(
                "uses YAML anchors or aliases (&name, *name, <<), which layout and demand "
                "files do not allow; write every value out"
            )
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_NESTING:
                raise _Refused(f"lists and tables nested more than {MAX_NESTING} deep")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        if isinstance(event, yaml.NodeEvent):
            nodes += 1
            if nodes > MAX_YAML_NODES:
                raise _Refused(f"more than {MAX_YAML_NODES} YAML nodes")


def load_yaml(text: str, path: Path, error: type[Exception]) -> Any:
    """Parse one YAML document safely (no anchors or aliases, no duplicate keys)."""
    loader = _yaml_loader()

    def parse(t: str) -> Any:
        import yaml

        _yaml_scan(t, loader)
        return yaml.load(t, Loader=loader)  # a SafeLoader subclass

    return parse_text(text, path, "YAML", error, parse)

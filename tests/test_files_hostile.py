"""Hostile layout and demand files: one line naming the file, ConfigError/DemandError, exit 2.

Every case is tried in every format it applies to (layouts: TOML, YAML, JSON; demands:
CSV, JSON), from Python and from the command line.
"""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

import thrustalloc as ta
from thrustalloc import files
from thrustalloc._input import MAX_NAME_LENGTH, QUOTE_LIMIT, short
from thrustalloc.cli import main

LAYOUT_FORMATS = ("toml", "yaml", "json")
DEMAND_FORMATS = ("csv", "json")


def thruster(name="T1", direction=(1.0, 0.0, 0.0)):
    return {"name": name, "position": [0.0, 0.2, 0.0], "direction": list(direction), "f_max": 0.04}


def layout(n=2, **first):
    ts = [thruster(f"T{i + 1}") for i in range(n)]
    ts[0].update(first)
    return {"thrusters": ts}


def layout_text(data, fmt):
    if fmt == "json":
        return json.dumps(data)
    if fmt == "yaml":
        return yaml.safe_dump(data)
    out = []
    for t in data["thrusters"]:
        out.append("[[thrusters]]")
        out += [f"{k} = {json.dumps(v)}" for k, v in t.items()]
    return "\n".join(out) + "\n"


def demand_text(rows, fmt):
    if fmt == "json":
        return json.dumps(rows)
    cols = list(rows[0])
    lines = [",".join(cols)] + [",".join(str(r[c]) for c in cols) for r in rows]
    return "\n".join(lines) + "\n"


DEMAND = {"name": "d1", "Tx": 0, "Ty": 0, "Tz": 0, "Fx": 0.01, "Fy": 0.01, "Fz": 0.02}


def expect_layout_error(path, *fragments):
    with pytest.raises(ta.ConfigError, match=f"^{re.escape(str(path))}: ") as info:
        ta.load_config(path)
    return check_message(str(info.value), path, fragments)


def expect_demand_error(path, *fragments):
    with pytest.raises(ta.DemandError, match=f"^{re.escape(str(path))}: ") as info:
        ta.load_demands(path)
    return check_message(str(info.value), path, fragments)


def check_message(msg, path, fragments):
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    assert len(msg) < 400 + len(str(path)), msg
    for frag in fragments:
        assert frag in msg, (frag, msg)
    return msg


def expect_cli_exit_2(argv, path, capsys):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0]
    assert "Traceback" not in err
    return lines[0]


def cli_layout(path, capsys):
    return expect_cli_exit_2(["check", str(path)], path, capsys)


def cli_demands(path, capsys):
    return expect_cli_exit_2(
        ["compare", "--demands", str(path), "--allocators", "lp"], path, capsys
    )


# ---------------------------------------------------------------------- not text
@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_random_bytes_layout(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    path.write_bytes(np.random.default_rng(1).bytes(4096))
    expect_layout_error(path, "not")
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_binary_without_nul_layout_is_not_utf8(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    path.write_bytes(bytes(range(0x80, 0x100)) * 4)
    expect_layout_error(path, "not UTF-8")
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
@pytest.mark.parametrize("encoding, fragment", [("utf-16-le", "NUL"), ("utf-16", "UTF-16")])
def test_utf16_layout_with_and_without_bom(tmp_path, capsys, fmt, encoding, fragment):
    path = tmp_path / f"layout.{fmt}"
    path.write_bytes(layout_text(layout(), fmt).encode(encoding))
    expect_layout_error(path, fragment)
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", DEMAND_FORMATS)
@pytest.mark.parametrize(
    "content, fragment",
    [
        (np.random.default_rng(2).bytes(2048), "not"),
        ("name,Tx,Ty,Tz,Fx,Fy,Fz\nd,0,0,0,0,0,1\n".encode("utf-16-le"), "NUL"),
        ("name,Tx,Ty,Tz,Fx,Fy,Fz\nd,0,0,0,0,0,1\n".encode("utf-16"), "UTF-16"),
        (b"\x89PNG\r\n\x1a\n" + bytes(range(0x80, 0xFF)), "not UTF-8"),
    ],
)
def test_demand_file_that_is_not_text(tmp_path, capsys, fmt, content, fragment):
    path = tmp_path / f"demands.{fmt}"
    path.write_bytes(content)
    expect_demand_error(path, fragment)
    cli_demands(path, capsys)


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "layout.toml"
    path.write_bytes(b"\xef\xbb\xbf" + layout_text(layout(), "toml").encode())
    assert ta.load_config(path).names == ("T1", "T2")
    dpath = tmp_path / "d.csv"
    dpath.write_bytes(b"\xef\xbb\xbf" + demand_text([DEMAND], "csv").encode())
    assert ta.load_demands(dpath).names == ("d1",)


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_raw_control_character_in_layout_file(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    text = layout_text(layout(), fmt).replace("T2", "T\x1b[31m2")
    path.write_text(text, encoding="utf-8")
    msg = expect_layout_error(path, "control character U+001B", "line")
    assert "\x1b" not in msg
    assert "\x1b" not in cli_layout(path, capsys)


# ---------------------------------------------------------------------- unreadable
@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_directory_named_like_a_layout(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    path.mkdir()
    expect_layout_error(path, "is a directory")
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", DEMAND_FORMATS)
def test_directory_named_like_demands(tmp_path, capsys, fmt):
    path = tmp_path / f"demands.{fmt}"
    path.mkdir()
    expect_demand_error(path, "is a directory")
    cli_demands(path, capsys)


def _deny_reads(monkeypatch, path):
    """Make ``open(path, 'rb')`` fail as for a file without read permission.

    chmod 000 does not stop root (which runs CI containers), so the permission error
    is injected where the file is opened.
    """
    real_open, real_os_open = open, os.open

    def fake_open(file, *args, **kwargs):
        if os.fspath(file) == os.fspath(path):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_open(file, *args, **kwargs)

    def fake_os_open(file, *args, **kwargs):
        if os.fspath(file) == os.fspath(path):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_os_open(file, *args, **kwargs)

    monkeypatch.setattr("builtins.open", fake_open)
    monkeypatch.setattr("os.open", fake_os_open)


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_layout_without_read_permission(tmp_path, capsys, monkeypatch, fmt):
    path = tmp_path / f"layout.{fmt}"
    path.write_text(layout_text(layout(), fmt))
    path.chmod(0)
    try:
        if os.geteuid() == 0:
            _deny_reads(monkeypatch, path)
        expect_layout_error(path, "permission denied")
        cli_layout(path, capsys)
    finally:
        path.chmod(0o644)


@pytest.mark.parametrize("fmt", DEMAND_FORMATS)
def test_demands_without_read_permission(tmp_path, capsys, monkeypatch, fmt):
    path = tmp_path / f"demands.{fmt}"
    path.write_text(demand_text([DEMAND], fmt))
    if os.geteuid() == 0:
        _deny_reads(monkeypatch, path)
    else:
        path.chmod(0)
    expect_demand_error(path, "permission denied")
    cli_demands(path, capsys)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs a POSIX FIFO")
def test_fifo_is_refused_without_blocking(tmp_path):
    path = tmp_path / "layout.toml"
    os.mkfifo(path)
    expect_layout_error(path, "not a regular file")
    dpath = tmp_path / "d.csv"
    os.mkfifo(dpath)
    expect_demand_error(dpath, "not a regular file")


def test_path_with_nul_or_wrong_type_is_a_config_error():
    with pytest.raises(ta.ConfigError, match="not a usable file name"):
        ta.load_config("lay\x00out.toml")
    with pytest.raises(ta.ConfigError, match="expected a built-in name or a file path"):
        ta.load_config(12)  # type: ignore[arg-type]
    with pytest.raises(ta.DemandError, match="not a usable file name"):
        ta.load_demands("d\x00.csv")


# ---------------------------------------------------------------------- YAML bombs
BILLION_LAUGHS = """\
a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
thrusters: *i
"""

MERGE_KEY = """\
base: &base {position: [0, 0.2, 0], direction: [1, 0, 0], f_max: 0.04}
thrusters:
  - <<: *base
    name: T1
"""


@pytest.mark.parametrize("text", [BILLION_LAUGHS, MERGE_KEY], ids=["billion-laughs", "merge"])
def test_yaml_anchors_and_aliases_are_refused(tmp_path, capsys, text):
    path = tmp_path / "layout.yaml"
    path.write_text(text)
    expect_layout_error(path, "anchors or aliases")
    cli_layout(path, capsys)


def test_yaml_many_nodes_and_deep_nesting(tmp_path, capsys):
    path = tmp_path / "layout.yaml"
    path.write_text("thrusters: [" + ",".join(["0"] * 250_000) + "]\n")
    expect_layout_error(path, "YAML nodes")
    deep = tmp_path / "deep.yaml"
    deep.write_text("thrusters: " + "[" * 5000 + "]" * 5000 + "\n")
    expect_layout_error(deep, "nested")
    cli_layout(deep, capsys)


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_deep_nesting_in_toml_and_json(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    inner = "[" * 100_000 + "]" * 100_000
    path.write_text(f"thrusters = {inner}\n" if fmt == "toml" else f'{{"thrusters": {inner}}}')
    expect_layout_error(path, "nested")
    cli_layout(path, capsys)
    dpath = tmp_path / "d.json"
    dpath.write_text(inner)
    expect_demand_error(dpath, "nested")


# ---------------------------------------------------------------------- size limits
@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_more_thrusters_than_the_limit_are_refused(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    path.write_text(layout_text(layout(files.MAX_THRUSTERS + 1), fmt))
    assert path.stat().st_size < files.MAX_LAYOUT_BYTES  # the count is what is refused
    expect_layout_error(path, f"{files.MAX_THRUSTERS + 1} thrusters", str(files.MAX_THRUSTERS))
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_layout_at_the_thruster_limit_loads(tmp_path, fmt):
    data = layout(files.MAX_THRUSTERS)
    for i, t in enumerate(data["thrusters"]):
        t["direction"] = [float(np.cos(i)), float(np.sin(i)), 0.0]
    path = tmp_path / f"big.{fmt}"
    path.write_text(layout_text(data, fmt))
    assert ta.load_config(path).n == files.MAX_THRUSTERS


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_layout_file_above_the_size_limit_is_refused_before_parsing(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    text = layout_text(layout(), fmt)
    pad = " " * (files.MAX_LAYOUT_BYTES + 10)
    path.write_text(text + pad if fmt != "toml" else text + "#" + pad)
    expect_layout_error(path, "too large", "limit")
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", DEMAND_FORMATS)
def test_more_demands_than_the_limit_are_refused(tmp_path, capsys, fmt):
    rows = [{**DEMAND, "name": f"d{i}"} for i in range(files.MAX_DEMANDS + 1)]
    path = tmp_path / f"demands.{fmt}"
    path.write_text(demand_text(rows, fmt))
    expect_demand_error(path, "demands", f"limit of {files.MAX_DEMANDS}")
    cli_demands(path, capsys)


def test_demand_file_above_the_size_limit(tmp_path):
    path = tmp_path / "demands.csv"
    with open(path, "w") as fh:
        fh.write(demand_text([DEMAND], "csv"))
        fh.truncate(files.MAX_DEMAND_BYTES + 1)
    expect_demand_error(path, "too large")


# ---------------------------------------------------------------------- CSV columns
@pytest.mark.parametrize(
    "header, fragment",
    [
        ("name,Tx,Ty,Tz,Fx,Fy,Fz,Tx", "'Tx' appears twice (columns 2 and 8)"),
        ("name,Tx,Ty,Tz,Fx,Fy,Fz,Fz", "'Fz' appears twice"),
        ("name,name,Tx,Ty,Tz,Fx,Fy,Fz", "'name' appears twice"),
        ("name,Tx,,Ty,Tz,Fx,Fy,Fz", "column 3 has no name"),
        (",Tx,Ty,Tz,Fx,Fy,Fz", "column 1 has no name"),
        ("name,Tx,Ty,Tz,Fx,Fy, ", "column 7 has no name"),
    ],
)
def test_csv_repeated_or_empty_column_name(tmp_path, capsys, header, fragment):
    path = tmp_path / "demands.csv"
    n = len(header.split(","))
    path.write_text(header + "\n" + ",".join(["0.01"] * n) + "\n")
    expect_demand_error(path, "header", fragment)
    cli_demands(path, capsys)


@pytest.mark.parametrize("sep", [";", "\t"])
def test_csv_with_another_separator_says_so(tmp_path, capsys, sep):
    path = tmp_path / "demands.csv"
    path.write_text(sep.join(["name", "Tx", "Ty", "Tz", "Fx", "Fy", "Fz"]) + "\n")
    expect_demand_error(path, "separate the columns with commas")
    cli_demands(path, capsys)


def test_positions_too_large_for_a_torque_arm(tmp_path, capsys):
    path = tmp_path / "layout.json"
    data = layout()
    data["thrusters"][0]["position"] = [1e308, 0.0, 0.0]
    data["com"] = [-1e308, 0.0, 0.0]
    path.write_text(json.dumps(data))
    expect_layout_error(path, "at most 1e+06 m")
    cli_layout(path, capsys)


def test_unknown_thruster_message_is_bounded_for_large_layouts():
    n = 1000
    cfg = ta.ThrusterConfig(
        [f"T{i}" for i in range(n)],
        np.tile([0.0, 0.2, 0.0], (n, 1)),
        np.tile([1.0, 0, 0], (n, 1)),
        f_max=0.04,
    )
    with pytest.raises(ta.ConfigError, match="unknown; valid names are T0, T1") as info:
        cfg.index(["nope" * 1000])
    assert len(str(info.value)) < 300 and "(1000 in all)" in str(info.value)


def test_csv_field_above_the_csv_module_limit(tmp_path, capsys):
    path = tmp_path / "demands.csv"
    path.write_text('name,Tx,Ty,Tz,Fx,Fy,Fz\n"' + "x" * 200_000 + '",0,0,0,0,0,1\n')
    expect_demand_error(path, "does not parse as CSV")
    cli_demands(path, capsys)


@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_repeated_key_in_layout_is_refused(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    if fmt == "json":
        text = json.dumps(layout())
        text = text.replace('"f_max": 0.04', '"f_max": 0.04, "f_max": 4.0', 1)
    else:
        text = yaml.safe_dump(layout()).replace("f_max: 0.04", "f_max: 0.04\n  f_max: 4.0", 1)
    path.write_text(text)
    expect_layout_error(path, "'f_max' appears twice")
    cli_layout(path, capsys)


def test_repeated_key_in_toml_layout_does_not_parse(tmp_path, capsys):
    path = tmp_path / "layout.toml"
    path.write_text(
        layout_text(layout(), "toml").replace("f_max = 0.04", "f_max = 0.04\nf_max = 4", 1)
    )
    expect_layout_error(path, "does not parse as TOML")
    cli_layout(path, capsys)


def test_repeated_key_in_json_demands(tmp_path, capsys):
    path = tmp_path / "d.json"
    path.write_text('[{"Tx": 0, "Ty": 0, "Tz": 0, "Fx": 0, "Fy": 0, "Fz": 1, "Fz": 2}]')
    expect_demand_error(path, "'Fz' appears twice")
    cli_demands(path, capsys)


# ---------------------------------------------------------------------- names
NAME_ESCAPES = {
    # the same name "T<BEL>1" written as an escape in each format
    "toml": '"T\\u00071"',
    "json": '"T\\u00071"',
    "yaml": '"T\\a1"',
}


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
def test_escaped_control_character_in_thruster_name(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    text = layout_text(layout(), fmt)
    quoted = {"toml": '"T1"', "json": '"T1"', "yaml": "T1"}[fmt]
    text = text.replace(quoted, NAME_ESCAPES[fmt], 1)
    path.write_text(text)
    msg = expect_layout_error(path, "U+0007", "#1")
    assert "\x07" not in msg
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", LAYOUT_FORMATS)
@pytest.mark.parametrize(
    "name, fragment",
    [
        ("T" * (MAX_NAME_LENGTH + 1), "too long"),
        ("x" * 1_000_000, "too long"),
        ("T\u202e1", "U+202E"),  # right-to-left override: renders as another name
        ("T1,T2", "','"),
        (" T1", "leading or trailing spaces"),
    ],
    ids=["65-chars", "million-chars", "rtl-override", "comma", "leading-space"],
)
def test_bad_thruster_names(tmp_path, capsys, fmt, name, fragment):
    path = tmp_path / f"layout.{fmt}"
    path.write_text(layout_text(layout(name=name), fmt))
    if path.stat().st_size > files.MAX_LAYOUT_BYTES:
        expect_layout_error(path, "too large")
        return
    msg = expect_layout_error(path, fragment)
    assert len(msg) < 300
    cli_layout(path, capsys)


@pytest.mark.parametrize("fmt", DEMAND_FORMATS)
@pytest.mark.parametrize(
    "name, fragment",
    [("d" * (MAX_NAME_LENGTH + 1), "too long"), ("d\u00071", "U+0007"), ("d\u200b", "U+200B")],
    ids=["65-chars", "bell", "zero-width-space"],
)
def test_bad_demand_names(tmp_path, capsys, fmt, name, fragment):
    path = tmp_path / f"demands.{fmt}"
    if fmt == "csv" and "\u0007" in name:
        name = "d1"  # a raw control character in CSV is refused as not plain text
        fragment = "U+0007"
        path.write_text(demand_text([{**DEMAND, "name": "d\u00071"}], fmt))
    else:
        path.write_text(demand_text([{**DEMAND, "name": name}], fmt))
    msg = expect_demand_error(path, fragment)
    assert len(msg) < 300
    cli_demands(path, capsys)


def test_names_of_python_built_demands_are_checked_too():
    with pytest.raises(ta.DemandError, match="U\\+001B"):
        ta.Demands.from_array([[0, 0, 0, 0, 0, 1]], names=["d\x1b[2J"])
    with pytest.raises(ta.DemandError, match="used twice"):
        ta.Demands.from_array([[0, 0, 0, 0, 0, 1]] * 2, names=["d", "d"])


def test_names_of_python_built_layouts_are_checked_too():
    with pytest.raises(ta.ConfigError, match="U\\+0000"):
        ta.ThrusterConfig(["T\x00"], [[0, 0.2, 0]], [[1, 0, 0]], f_max=0.04)
    with pytest.raises(ta.ConfigError, match="too long"):
        ta.ThrusterConfig(["T" * 100], [[0, 0.2, 0]], [[1, 0, 0]], f_max=0.04)


# ---------------------------------------------------------------------- values
@pytest.mark.parametrize("fmt", ["toml", "json", "yaml"])
def test_huge_integer_is_a_config_error_not_overflow(tmp_path, capsys, fmt):
    path = tmp_path / f"layout.{fmt}"
    text = layout_text(layout(), fmt).replace("0.04", "1" + "0" * 400, 1)
    path.write_text(text)
    msg = expect_layout_error(path, "f_max")
    assert "0" * 100 not in msg  # the value is quoted only up to a short length
    cli_layout(path, capsys)


def test_huge_integer_in_demands(tmp_path, capsys):
    path = tmp_path / "d.json"
    path.write_text(json.dumps([{**DEMAND, "Fz": 10**400}]))
    msg = expect_demand_error(path, "'Fz'", "finite")
    assert "0" * 100 not in msg
    cli_demands(path, capsys)


def test_long_values_are_quoted_short(tmp_path):
    path = tmp_path / "layout.json"
    data = layout()
    data["thrusters"][1]["f_max"] = "big" * 10_000
    path.write_text(json.dumps(data))
    msg = expect_layout_error(path, "f_max", "30000 characters")
    assert len(msg) < 250
    data = layout()
    data["thrusters"][1]["direction"] = {"x" * 5000: 1}
    path.write_text(json.dumps(data))
    assert len(expect_layout_error(path, "direction")) < 250
    data = layout()
    data["thrusters"][1]["q" * 5000] = 1
    path.write_text(json.dumps(data))
    assert len(expect_layout_error(path, "unknown key")) < 300


def test_short_is_bounded_for_any_value():
    assert short("abc") == "'abc'"
    for value in ("x" * 10**6, list(range(10**5)), {str(i): i for i in range(10**4)}, 10**3000):
        assert len(short(value)) <= 2 * QUOTE_LIMIT + 20
    assert "1000000 characters" in short("x" * 10**6)


# ---------------------------------------------------------------------- end to end
def test_cli_subprocess_exit_code_and_no_traceback(tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(BILLION_LAUGHS)
    binary = tmp_path / "d.csv"
    binary.write_bytes(np.random.default_rng(3).bytes(1000))
    for argv in (["check", str(bomb)], ["compare", "--demands", str(binary)]):
        proc = subprocess.run(
            [sys.executable, "-m", "thrustalloc", *argv], capture_output=True, text=True
        )
        assert proc.returncode == 2
        assert proc.stdout == ""
        assert len(proc.stderr.strip().splitlines()) == 1
        assert "Traceback" not in proc.stderr

import copy
import json
import re

import numpy as np
import pytest
import yaml

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.files import config_to_dict

GOOD = {
    "thrusters": [
        {"name": "A", "position": [0.0, -0.2, 0.0], "direction": [1.0, 0.0, 0.0], "f_max": 0.04},
        {
            "name": "B",
            "position": [0.0, 0.2, 0.0],
            "direction": [0.0, 1.0, 0.0],
            "f_max": 0.04,
            "f_min": 0.001,
        },
    ],
    "com": [0.0, 0.0, 0.0],
}


def write_toml(path, data):
    lines = []
    for key, value in data.items():
        if key != "thrusters":
            lines.append(f"{key} = {json.dumps(value)}")
    if not data["thrusters"]:
        lines.append("thrusters = []")
    for t in data["thrusters"]:
        lines.append("[[thrusters]]")
        for k, v in t.items():
            lines.append(f"{k} = {json.dumps(v)}")
    path.write_text("\n".join(lines) + "\n")


def write(tmp_path, data, fmt):
    path = tmp_path / f"layout.{fmt}"
    if fmt == "json":
        path.write_text(json.dumps(data))
    elif fmt == "yaml":
        path.write_text(yaml.safe_dump(data))
    else:
        write_toml(path, data)
    return path


@pytest.mark.parametrize("fmt", ["toml", "yaml", "json"])
def test_round_trip_save_and_load(tmp_path, paper16, fmt):
    path = ta.save_config(paper16.with_com([0.01, 0.02, -0.03]), tmp_path / f"p.{fmt}")
    back = ta.load_config(path)
    assert back.names == paper16.names
    np.testing.assert_array_equal(back.positions, paper16.positions)
    np.testing.assert_array_equal(back.directions, paper16.directions)
    np.testing.assert_array_equal(back.f_max, paper16.f_max)
    np.testing.assert_array_equal(back.com, [0.01, 0.02, -0.03])


@pytest.mark.parametrize("fmt", ["toml", "yaml", "json"])
def test_good_layout_loads_in_every_format_with_default_f_min(tmp_path, fmt):
    cfg = ta.load_config(write(tmp_path, GOOD, fmt))
    assert cfg.names == ("A", "B")
    np.testing.assert_array_equal(cfg.f_min, [0.0, 0.001])


def mutate(path_in_item, value, *, delete=False):
    data = copy.deepcopy(GOOD)
    target = data["thrusters"][1]
    if delete:
        del target[path_in_item]
    else:
        target[path_in_item] = value
    return data


BAD_CASES = {
    "missing field": (mutate("f_max", None, delete=True), ["'B'", "missing field 'f_max'"]),
    "unknown key": (mutate("fmax", 0.04), ["'B'", "unknown key 'fmax'", "did you mean 'f_max'"]),
    "zero direction": (mutate("direction", [0.0, 0.0, 0.0]), ["'B'", "direction", "norm 0"]),
    "non-unit direction": (mutate("direction", [0.0, 2.0, 0.0]), ["'B'", "direction", "norm 2"]),
    "f_max <= f_min": (mutate("f_max", 0.001), ["'B'", "f_max", "greater than f_min"]),
    "negative f_min": (mutate("f_min", -0.01), ["'B'", "f_min", "only push"]),
    "short vector": (mutate("position", [0.0, 1.0]), ["'B'", "position", "3 numbers", "found 2"]),
    "wrong type": (mutate("f_max", "big"), ["'B'", "f_max", "expected a number", "'big'"]),
    "bool as number": (mutate("f_max", True), ["'B'", "f_max", "expected a number"]),
    "empty name": (mutate("name", ""), ["#2", "name is empty"]),
    "duplicate name": (mutate("name", "A"), ["#2", "'A' duplicates thruster #1"]),
    "empty list": ({"thrusters": []}, ["thrusters", "empty"]),
    "unknown top key": ({**GOOD, "comm": [0, 0, 0]}, ["unknown key 'comm'", "'com'"]),
}


@pytest.mark.parametrize("fmt", ["toml", "yaml", "json"])
@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_layout_gives_one_line_naming_file_item_and_field(tmp_path, fmt, case):
    data, fragments = BAD_CASES[case]
    path = write(tmp_path, data, fmt)
    with pytest.raises(ta.ConfigError, match=f"^{re.escape(str(path))}: ") as info:
        ta.load_config(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path))
    for frag in fragments:
        assert frag in msg
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_nan_and_inf_are_rejected(tmp_path, fmt):
    for bad in (float("nan"), float("inf")):
        path = write(tmp_path, mutate("position", [0.0, bad, 0.0]), fmt)
        with pytest.raises(ta.ConfigError, match=r"'B'.*position\[1\].*finite"):
            ta.load_config(path)


def test_nan_in_toml_is_rejected(tmp_path):
    path = tmp_path / "nan.toml"
    path.write_text(
        '[[thrusters]]\nname = "A"\nposition = [0.0, nan, 0.0]\n'
        "direction = [1.0, 0.0, 0.0]\nf_max = 0.04\n"
    )
    with pytest.raises(ta.ConfigError, match=r"'A'.*position\[1\].*finite"):
        ta.load_config(path)


@pytest.mark.parametrize(
    "content, fragment",
    [
        ("", "empty"),
        ("   \n", "empty"),
        ("[[thrusters]\nname=", "does not parse as TOML"),
    ],
)
def test_empty_or_unparsable_file(tmp_path, content, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    with pytest.raises(ta.ConfigError, match=fragment):
        ta.load_config(path)


def test_missing_file_names_the_builtins(tmp_path):
    with pytest.raises(ta.ConfigError, match="no such file.*paper16"):
        ta.load_config(tmp_path / "nope.toml")


def test_cli_bad_layout_exit_2_one_line_no_traceback(tmp_path, capsys):
    path = write(tmp_path, mutate("direction", [0.0, 0.5, 0.0]), "toml")
    assert main(["cdop", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and "'B'" in err and "direction" in err


def test_config_to_dict_is_the_file_schema(paper16):
    d = config_to_dict(paper16)
    assert set(d) == {"thrusters", "com"}
    assert set(d["thrusters"][0]) == {"name", "position", "direction", "f_max", "f_min"}


def test_paper_table1_demands_are_named_rows(table1):
    from conftest import PAPER_TABLE1

    assert table1.names == tuple(f"demand{i}" for i in range(1, 6))
    np.testing.assert_array_equal(table1.wrenches, PAPER_TABLE1)


@pytest.mark.parametrize("ext", ["csv", "json"])
def test_demands_round_trip(tmp_path, table1, ext):
    back = ta.load_demands(ta.save_demands(table1, tmp_path / f"d.{ext}"))
    assert back.names == table1.names
    np.testing.assert_array_equal(back.wrenches, table1.wrenches)


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("Tx,Ty,Tz,Fx,Fy\n0,0,0,0,0\n", ["header", "missing column 'Fz'"]),
        ("Tx,Ty,Tz,Fx,Fy,Fz,Mx\n0,0,0,0,0,0,1\n", ["header", "unknown column 'Mx'"]),
        ("Tx,Ty,Tz,Fx,Fy,Fz\n0,0,0,0,0,0\n0,0,abc,0,0,0\n", ["row 3", "'Tz'", "'abc'"]),
        ("Tx,Ty,Tz,Fx,Fy,Fz\n0,0,0,nan,0,0\n", ["row 2", "'Fx'", "finite"]),
        ("Tx,Ty,Tz,Fx,Fy,Fz\n0,0,0,0,0\n", ["row 2", "missing column 'Fz'"]),
        ("Tx,Ty,Tz,Fx,Fy,Fz\n", ["no demands"]),
    ],
)
def test_bad_demand_csv(tmp_path, text, fragments):
    path = tmp_path / "d.csv"
    path.write_text(text)
    with pytest.raises(ta.DemandError, match=f"^{re.escape(str(path))}: ") as info:
        ta.load_demands(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    for frag in fragments:
        assert frag in msg


def test_bad_demand_json(tmp_path):
    path = tmp_path / "d.json"
    path.write_text(json.dumps([{"Tx": 0, "Ty": 0, "Tz": 0, "Fx": 0, "Fy": 0, "Fzz": 1}]))
    with pytest.raises(ta.DemandError, match="demand 1: unknown column 'Fzz'; did you mean 'Fz'"):
        ta.load_demands(path)

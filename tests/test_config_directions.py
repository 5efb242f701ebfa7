"""Hand-written directions: within 1e-3 of unit length they are normalised, else refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.config import UNIT_TOL

CANTED = [[0.7071, 0.7071, 0.0], [0.577, 0.577, 0.577], [0.0, -0.8, 0.6001], [1.0009, 0, 0]]


def layout(direction):
    return {
        "thrusters": [
            {"name": "A", "position": [0.0, 0.2, 0.0], "direction": direction, "f_max": 0.04},
            {"name": "B", "position": [0.0, -0.2, 0.0], "direction": [1, 0, 0], "f_max": 0.04},
        ]
    }


def write(path, data):
    if path.suffix == ".json":
        path.write_text(json.dumps(data))
    elif path.suffix == ".yaml":
        path.write_text(yaml.safe_dump(data))
    else:
        lines = []
        for t in data["thrusters"]:
            lines.append("[[thrusters]]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in t.items()]
        path.write_text("\n".join(lines) + "\n")
    return path


def test_tolerance_is_the_documented_one():
    assert UNIT_TOL == 1e-3
    assert "1e-3" in ta.ThrusterConfig.__doc__


@pytest.mark.parametrize("fmt", ["toml", "yaml", "json"])
@pytest.mark.parametrize("direction", CANTED)
def test_nearly_unit_direction_is_accepted_and_normalised(tmp_path, fmt, direction):
    cfg = ta.load_config(write(tmp_path / f"l.{fmt}", layout(direction)))
    e = cfg.directions[0]
    assert np.linalg.norm(e) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(e, np.array(direction) / np.linalg.norm(direction), rtol=1e-15)
    # the matrices use the normalised vector
    np.testing.assert_allclose(cfg.B[:, 0], e, rtol=0, atol=0)
    np.testing.assert_allclose(cfg.A[:, 0], np.cross([0.0, 0.2, 0.0], e), atol=1e-16)


@pytest.mark.parametrize("fmt", ["toml", "yaml", "json"])
def test_save_config_writes_the_normalised_vector(tmp_path, fmt):
    cfg = ta.load_config(write(tmp_path / f"in.{fmt}", layout([0.7071, 0.7071, 0.0])))
    out = ta.save_config(cfg, tmp_path / f"out.{fmt}")
    raw = out.read_text()
    assert "0.7071," not in raw and "0.7071]" not in raw  # the hand-written value is gone
    back = ta.load_config(out)
    np.testing.assert_array_equal(back.directions, cfg.directions)
    assert np.linalg.norm(back.directions[0]) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize(
    "direction, norm",
    [([0.99, 0, 0], "0.99"), ([0.7, 0.7, 0], "0.9899"), ([1.0011, 0, 0], "1.0011")],
)
def test_direction_further_off_is_refused_with_the_fix(tmp_path, capsys, direction, norm):
    path = write(tmp_path / "l.toml", layout(direction))
    with pytest.raises(ta.ConfigError, match="expected a unit vector") as info:
        ta.load_config(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "'A'" in msg and f"norm {norm}" in msg
    assert "divide it by its norm" in msg and "0.001" in msg
    assert main(["check", str(path)]) == 2
    assert "divide it by its norm" in capsys.readouterr().err


def test_python_built_layout_is_normalised_too():
    cfg = ta.ThrusterConfig(["A"], [[0, 0.2, 0]], [[0.577, 0.577, 0.577]], f_max=0.04)
    np.testing.assert_allclose(cfg.directions[0], np.full(3, 3**-0.5), rtol=1e-15)
    assert not cfg.directions.flags.writeable


def test_unit_directions_are_kept_bit_for_bit_through_a_rebuild():
    """Normalising again a vector already unit to round-off would move its last bits."""
    import pickle

    rng = np.random.default_rng(4)
    d = rng.normal(size=(40, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cfg = ta.ThrusterConfig(
        names=[f"R{i}" for i in range(40)],
        positions=rng.uniform(-1, 1, (40, 3)),
        directions=d,
        f_max=1.0,
    )
    np.testing.assert_array_equal(cfg.directions, d)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(cfg)).D, cfg.D)

import json

import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.solvers import all_backends, get_backend


def test_backends_json_lists_every_available_backend_with_its_labels(capsys):
    assert main(["backends", "--format", "json"]) == 0
    rows = {r["backend"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == set(ta.available_backends())
    for name, r in rows.items():
        b = get_backend(name)
        assert set(r["kinds"]) == set(b.kinds)
        assert set(r["exact"]) | set(r["approximate"]) == set(b.kinds)
        assert set(r["approximate"]) == {k for k in b.kinds if b.is_approximate(k)}
        assert r["installed"] is True


def test_exact_filter_agrees_with_the_labels():
    for kind in ("lp", "qp"):
        exact = ta.available_backends(kind, exact=True)
        approx = ta.available_backends(kind, exact=False)
        assert set(exact) | set(approx) == set(ta.available_backends(kind))
        assert not set(exact) & set(approx)
        assert all(not get_backend(b).is_approximate(kind) for b in exact)
    # the defaults of lp and qp are exact for their kind
    assert "simplex" in ta.available_backends("lp", exact=True)
    assert "daqp" in ta.available_backends("qp", exact=True)


def test_the_retired_explicit_backend_is_unknown_and_the_error_names_the_valid_ones(
    paper16, capsys
):
    valid = [b.name for b in all_backends()]
    assert "explicit" not in valid
    with pytest.raises(ta.BackendNotFound, match=r"unknown solver backend 'explicit'") as info:
        ta.allocator("lp", paper16, backend="explicit")
    assert all(name in str(info.value) for name in valid)
    capsys.readouterr()
    assert main(["compare", "--backend", "explicit"]) == 2
    err = capsys.readouterr().err
    assert "'explicit'" in err and "simplex" in err and "Traceback" not in err


def test_backends_table_marks_approximate_kinds(capsys):
    assert main(["backends"]) == 0
    out = capsys.readouterr().out.splitlines()
    header = out[0].split()
    assert header == ["backend", "solves", "exact", "approximate", "installed"]
    osqp = next(line.split() for line in out if line.startswith("osqp "))
    assert osqp[2] == "qp" and osqp[3] == "lp"  # its QPs certified by the KKT polish
    wrapped = next(line.split() for line in out if line.startswith("qpsolvers:osqp "))
    assert wrapped[2] == "-" and wrapped[3] == "qp"

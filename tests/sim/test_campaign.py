"""Campaigns: dispersed runs, seeded, the same in-process and on Dask."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.sim import (
    Campaign,
    Dispersions,
    Event,
    Simulation,
    campaign,
    default_scenario,
    run,
)
from thrustalloc.sim.campaigns import dispersed_scenario, summarise

SHORT = default_scenario(duration=20.0)
NONE = Dispersions(
    attitude_deg=0, rate_deg_s=0, misalignment_deg=0, thrust_scale=0, com_offset_m=0
)


def test_zero_dispersions_fly_the_nominal_run(paper16):
    c = campaign(SHORT, ["lp"], runs=2, seed=5, dispersions=NONE)
    nominal = run(SHORT, ta.allocator("lp", paper16))
    for r in c.runs:
        assert r.results["fuel_Ns"] == pytest.approx(nominal.fuel_Ns, rel=1e-12)
        assert r.results["final_attitude_error_deg"] == pytest.approx(
            nominal.final_attitude_error_deg, rel=1e-10
        )


def test_draws_follow_the_dispersions(paper16):
    d = Dispersions(attitude_deg=3, rate_deg_s=0.1, misalignment_deg=1, thrust_scale=0.05,
                    com_offset_m=0.01)  # fmt: skip
    tilts, scales, offsets, angles = [], [], [], []
    for i in range(200):
        sc, draws = dispersed_scenario(SHORT, d, 11, i)
        cos = np.clip(np.sum(sc.thrusters.directions * paper16.directions, axis=1), -1, 1)
        tilts.append(np.degrees(np.arccos(cos)))
        assert np.allclose(np.linalg.norm(sc.thrusters.directions, axis=1), 1)
        assert draws["max_misalignment_deg"] == pytest.approx(tilts[-1].max(), abs=1e-6)
        scales.append(sc.thrust_scale)
        offsets.append(sc.body.com - paper16.com)
        angles.append(ta.sim.attitude.attitude_error_deg(sc.initial.attitude, [1, 0, 0, 0]))
        assert sc.layout is SHORT.layout  # the allocator keeps the nominal layout
    tilts, scales, offsets = np.concatenate(tilts), np.concatenate(scales), np.array(offsets)
    # |N(0, 1 deg)| has mean sqrt(2/pi) deg; thrust scale and com have the sigmas asked
    assert tilts.mean() == pytest.approx(math.sqrt(2 / math.pi), rel=0.05)
    assert scales.std() == pytest.approx(0.05, rel=0.05) and abs(scales.mean() - 1) < 0.005
    assert offsets.std() == pytest.approx(0.01, rel=0.1)
    assert np.mean(angles) == pytest.approx(3 * math.sqrt(2 / math.pi), rel=0.1)


def test_runs_depend_on_seed_and_index_only():
    a = campaign(SHORT, ["lp", "nullspace"], runs=5, seed=7, chunk_size=2)
    b = campaign(SHORT, ["lp", "nullspace"], runs=5, seed=7, chunk_size=3)
    c = campaign(SHORT, ["lp", "nullspace"], runs=5, seed=8, chunk_size=2)
    assert a.records(timings=False) == b.records(timings=False)
    assert a.records(timings=False) != c.records(timings=False)
    assert [(r.allocator, r.index) for r in a.runs] == [
        (n, i) for n in ("lp", "nullspace") for i in range(5)
    ]
    fuels = [r.results["fuel_Ns"] for r in a.runs if r.allocator == "lp"]
    assert len(set(fuels)) == 5


def test_local_dask_cluster_gives_the_same_records():
    pytest.importorskip("distributed")
    kw = {"runs": 4, "seed": 3, "chunk_size": 2, "progress": False}
    here = campaign(SHORT, ["lp", "qp"], **kw)
    there = campaign(SHORT, ["lp", "qp"], scheduler="local:2", **kw)
    assert here.records(timings=False) == there.records(timings=False)
    assert here.summary[0]["fuel_Ns"] == there.summary[0]["fuel_Ns"]


def test_summary_percentiles():
    c = campaign(SHORT, ["lp"], runs=6, seed=1)
    fuel = [r.results["fuel_Ns"] for r in c.runs]
    s = c.summary[0]
    assert s["runs"] == 6 and s["settled"] == 0  # 20 s: too short to settle
    assert s["settling_time_s"]["p50"] is None
    assert s["fuel_Ns"]["p50"] == pytest.approx(np.median(fuel))
    assert s["fuel_Ns"]["p95"] == pytest.approx(np.percentile(fuel, 95))
    assert s["fuel_Ns"]["max"] == max(fuel)
    assert s["statuses"]["optimal"] == 6 * 200
    assert summarise(c.runs, ["lp"]) == c.summary


def test_random_failures_and_event_time_spread(paper16):
    sc = default_scenario(duration=50.0, events=(Event("off", "T1", 20.0, 1.0),))
    d = Dispersions(event_time_s=5.0, random_failure="stuck", failure_window=(10.0, 30.0))
    times, stuck = [], []
    for i in range(50):
        s, draws = dispersed_scenario(sc, d, 2, i)
        assert len(s.events) == 2
        times.append(s.events[0].time)
        ev = s.events[1]
        assert ev.kind == "stuck" and 10 <= ev.time <= 30 and ev.delay == 1.0
        assert 0 <= ev.thrust <= 0.04
        assert draws["failure"].startswith(paper16.names[int(ev.thruster)])
        stuck.append(ev.thruster)
    assert 15 <= min(times) < 17 and 23 < max(times) <= 25
    assert len(set(stuck)) > 5
    c = campaign(sc, ["lp"], runs=2, seed=2, dispersions=d)
    assert all(r.draws["failure"] for r in c.runs)


def test_campaign_bad_input():
    with pytest.raises(ta.OptionError, match="runs"):
        campaign(SHORT, ["lp"], runs=0)
    with pytest.raises(ta.OptionError, match="seed"):
        campaign(SHORT, ["lp"], runs=1, seed=-1)
    with pytest.raises(ta.OptionError, match="scheduler"):
        campaign(SHORT, ["lp"], runs=1, scheduler="nowhere")
    with pytest.raises(ta.ConfigError, match="random_failure"):
        Dispersions(random_failure="exploded")
    with pytest.raises(ta.ConfigError, match="failure_window"):
        Dispersions(failure_window=(5.0, 1.0))
    with pytest.raises(ta.ConfigError, match="misalignment_deg"):
        Dispersions(misalignment_deg=-1)


def test_cli_campaign(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(
        'duration = 20.0\nallocators = ["lp"]\n[dispersions]\nattitude_deg = 2.0\n'
        'random_failure = "off"\n',
        encoding="utf-8",
    )
    assert main(["simulate", str(path), "--runs", "3", "--seed", "4", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["seed"] == 4 and doc["dispersions"]["attitude_deg"] == 2.0
    assert [r["run"] for r in doc["runs"]] == [0, 1, 2]
    assert all(r["failure"] for r in doc["runs"])
    lib = campaign(path, runs=3, seed=4)
    assert [r["fuel_Ns"] for r in doc["runs"]] == [r.results["fuel_Ns"] for r in lib.runs]
    assert main(["simulate", str(path), "--runs", "3", "--seed", "4", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "campaign of 3 runs per allocator, seed 4" in out and "a random thruster off" in out
    for argv, expect in [
        (["--runs", "0"], "--runs"),
        (["--runs", "2", "--seed", "x"], "--seed"),
        (["--runs", "2", "--scheduler", "bogus"], "scheduler"),
        (["--scheduler", "local"], "add --runs"),
        (["--runs", "2", "--plot", str(tmp_path / "a.png")], "--plot"),
    ]:
        assert main(["simulate", str(path), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expect in err, err
    bad = tmp_path / "bad.toml"
    bad.write_text("[dispersions]\nattitude = 2.0\n", encoding="utf-8")
    assert main(["simulate", str(bad), "--runs", "2"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: dispersions: unknown key 'attitude'" in err


def test_simulate_flies_each_allocator_once_and_campaign_flies_many():
    sim = ta.simulate(SHORT, ["lp", "qp"])
    assert isinstance(sim, Simulation) and sim.scenario is SHORT
    assert sim.allocators == ("lp", "qp") and len(sim) == 2
    assert sim["qp"] is sim[1] and list(sim) == list(sim.results)
    assert isinstance(sim[:1], Simulation) and sim[:1].allocators == ("lp",)
    assert [d["allocator"] for d in sim.summary()] == ["lp", "qp"]
    alone = run(SHORT, ta.allocator("lp", SHORT.layout))
    assert sim["lp"].fuel_Ns == pytest.approx(alone.fuel_Ns, rel=1e-12)
    with pytest.raises(ta.OptionError, match="'pinv' was not run; run: lp, qp"):
        sim["pinv"]
    with pytest.raises(IndexError, match="out of range"):
        sim[2]
    # dispersed runs are a campaign, a call of its own with a result of its own
    with pytest.raises(TypeError, match="unexpected keyword argument 'runs'"):
        ta.simulate(SHORT, ["lp"], runs=2)
    c = campaign(SHORT, ["lp"], runs=2, seed=9)
    assert isinstance(c, Campaign) and [r.index for r in c.runs] == [0, 1]

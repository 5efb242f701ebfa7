"""The plant models in scenario files and runs: keys, wiring, steady states, bad values."""

from __future__ import annotations

import math
import re
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.cli import main
from thrustalloc.errors import ConfigError
from thrustalloc.sim import (
    Dispersions,
    Gains,
    Integral,
    PDController,
    PIDController,
    State,
    campaign,
    default_scenario,
    load_scenario,
    run,
    simulate,
)
from thrustalloc.sim.assembly import describe_models, scenario_controller
from thrustalloc.sim.attitude import quat_from_axis_angle
from thrustalloc.sim.body import Plant
from thrustalloc.sim.dispersions import dispersed_scenario, run_seed
from thrustalloc.sim.plant import (
    ConstantForce,
    ConstantTorque,
    Environment,
    ExecutionErrors,
    GravityGradient,
    HillFrame,
    SensorNoise,
    ThrusterResponse,
)

#: Fuel of the default 600 s manoeuvre per allocator, as the loop flew it before the
#: plant models were wired in (float.hex): a scenario without them must not move a bit.
FUEL_BEFORE = {
    "lp": "0x1.af6b01b04d0a5p+1",
    # on boxqp, the qp default since it replaced DAQP (0x1.bd27864c38e90p+1 there: the
    # two exact minimisers differ by round-off, 7e-12 of the fuel)
    "qp": "0x1.bd27864c45d60p+1",
    "pinv": "0x1.9471c99d45391p+1",
    "nullspace": "0x1.907d6547780dep+3",
}

#: Every plant key at its documented default (no orbit: an orbit changes the dynamics).
ALL_DEFAULTS = """
disturbances = []

[errors]
sigma = 0.0
relative = 0.0
angle = 0.0
seed = 0

[response]
rise_time = 0.0
fall_time = 0.0
min_impulse_bit = 0.0

[sensors]
attitude = 0.0
rate = 0.0
position = 0.0
velocity = 0.0
seed = 0

[controller]
attitude_rate = 0.0
position_rate = 0.0
attitude_window_deg = 10.0
position_window_m = 1.0
feedforward = false
"""

FULL = """
duration = 10.0
allocators = ["lp"]

[orbit]
radius = 6878137.0
model = "cw"

[[disturbances]]
kind = "gravity_gradient"

[[disturbances]]
kind = "torque"
torque = [0.0, 1e-6, 2e-5]

[[disturbances]]
kind = "force"
force = [1e-5, 0.0, 0.0]
frame = "body"

[errors]
sigma = 1e-3
relative = 0.01
angle = 0.002
seed = 7

[response]
rise_time = 0.01
fall_time = 0.02
min_impulse_bit = 1e-5

[sensors]
attitude = 1e-4
rate = 1e-5
position = 1e-3
velocity = 1e-5
seed = 3

[controller]
attitude_rate = 0.02
position_rate = 0.01
feedforward = true
"""


def _write(tmp_path: Path, text: str, name: str = "sc.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


# ---------------------------------------------------------------------- defaults
@pytest.mark.slow
def test_without_plant_models_the_default_manoeuvre_flies_bit_for_bit_as_before():
    sim = simulate(default_scenario(), list(FUEL_BEFORE))
    assert {r.allocator: r.fuel_Ns.hex() for r in sim} == FUEL_BEFORE


def test_every_plant_key_at_its_default_flies_bit_for_bit_as_none(tmp_path):
    explicit = load_scenario(_write(tmp_path, "duration = 60.0\n" + ALL_DEFAULTS))
    assert explicit.errors == ExecutionErrors() and explicit.sensors == SensorNoise()
    assert explicit.integral == Integral() and explicit.feedforward is False
    assert isinstance(scenario_controller(explicit), PDController)
    plain = default_scenario(duration=60.0)
    for name in ("lp", "qp"):
        a = run(explicit, ta.allocator(name, plain.layout)).record
        b = run(plain, ta.allocator(name, plain.layout)).record
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.impulse, b.impulse)


def test_scenario_file_keys_reach_the_models(tmp_path):
    sc = load_scenario(_write(tmp_path, FULL))
    assert sc.orbit == HillFrame(radius=6878137.0)
    gg, torque, force = sc.disturbances
    assert isinstance(gg, GravityGradient) and gg.orbit == sc.orbit
    np.testing.assert_array_equal(torque.torque, [0.0, 1e-6, 2e-5])
    assert force.frame == "body" and force.force.tolist() == [1e-5, 0.0, 0.0]
    assert sc.errors == ExecutionErrors(sigma=1e-3, relative=0.01, angle=0.002, seed=7)
    assert sc.response == ThrusterResponse(0.01, 0.02, 1e-5)
    assert sc.sensors == SensorNoise(1e-4, 1e-5, 1e-3, 1e-5, seed=3)
    assert sc.integral == Integral(attitude_rate=0.02, position_rate=0.01)
    assert sc.feedforward is True
    # mean motion instead of the radius: R = (mu / n^2)^(1/3)
    alt = load_scenario(_write(tmp_path, "[orbit]\nmean_motion = 0.0011\nmodel = 'nonlinear'\n"))
    assert alt.orbit.mean_motion == pytest.approx(0.0011, rel=1e-14)
    assert alt.orbit.model == "nonlinear" and alt.orbit.mu == 3.986004418e14
    assert load_scenario(_write(tmp_path, "[orbit]\n")).orbit == HillFrame()


def test_the_run_is_the_documented_loop_of_plant_controller_and_sensors(tmp_path):
    # every model on: run() must be exactly the loop the plant's interface describes
    sc = load_scenario(_write(tmp_path, FULL))
    result = run(sc, ta.allocator("lp", sc.layout))
    env = Environment(sc.orbit, sc.disturbances)
    plant = Plant(
        sc.layout, sc.body, sc.dynamics_step, environment=env, errors=sc.errors,
        response=sc.response,
    )  # fmt: skip
    ctrl = PIDController(
        sc.body, sc.target_attitude, sc.target_position, sc.gains, integral=sc.integral,
        orbit=sc.orbit, feedforward=env.feedforward(sc.body),
    )  # fmt: skip
    sensors = sc.sensors.sensors()
    alloc = ta.allocator("lp", sc.layout)
    x = sc.initial.vector()
    period, full = sc.control_period, np.full(sc.layout.n, sc.control_period)
    for k in range(sc.steps):
        w = ctrl(sensors.measure(State.from_vector(x)), k * period)
        f = np.clip(alloc.allocate(w).thrusts, sc.layout.f_min, sc.layout.f_max)
        plant.advance(x, f, full, period, t=k * period)
    np.testing.assert_array_equal(result.record.states[-1], x)
    assert result.record.states[-1, 0] != sc.initial.position[0]  # it did move


def test_errors_and_noise_are_seeded():
    base = default_scenario(duration=20.0)
    noisy = base.replace(
        errors=ExecutionErrors(sigma=2e-3, seed=1), sensors=SensorNoise(rate=1e-4, seed=1)
    )

    def fly(sc):  # a fresh allocator each run (qp warm-starts from its last answer)
        return run(sc, ta.allocator("qp", base.layout)).record

    a, b = fly(noisy), fly(noisy)
    np.testing.assert_array_equal(a.states, b.states)  # same seeds, same run
    exact = fly(base)
    reseeded = fly(noisy.replace(errors=replace(noisy.errors, seed=2)))
    assert not np.array_equal(a.impulse, exact.impulse)
    assert not np.array_equal(a.impulse, reseeded.impulse)


def test_campaign_runs_draw_their_own_error_and_noise_streams():
    sc = default_scenario(
        duration=5.0,
        errors=ExecutionErrors(sigma=1e-3, seed=4),
        sensors=SensorNoise(attitude=1e-4, seed=5),
    )
    still = Dispersions(0, 0, 0, 0, 0)  # nothing else dispersed: runs differ by the streams
    one, two = (dispersed_scenario(sc, still, 9, i)[0] for i in (0, 1))
    assert one.errors.seed == run_seed(4, 9, 0) != two.errors.seed == run_seed(4, 9, 1)
    assert one.sensors.seed == run_seed(5, 9, 0) != one.errors.seed
    assert one.errors.sigma == sc.errors.sigma and one.sensors.attitude == 1e-4
    c = campaign(sc, ["lp"], runs=2, seed=9, dispersions=still, progress=False)
    fuels = [r.results["fuel_Ns"] for r in c.runs]
    assert fuels[0] != fuels[1]
    again = campaign(sc, ["lp"], runs=2, seed=9, dispersions=still, progress=False)
    assert [r.results["fuel_Ns"] for r in again.runs] == fuels


def test_mean_cdop_and_rms_errors_are_what_the_record_says():
    sc = default_scenario(dynamics_step=0.01)
    r = run(sc, ta.allocator("lp", sc.layout))
    assert math.isnan(
        run(sc.replace(duration=30.0), ta.allocator("lp", sc.layout)).rms_position_error_m
    )
    rec = r.record
    again = ta.allocator("lp", sc.layout)  # the same answers, allocated afresh
    per_step = [again.allocate(w).cdop for w in rec.wrench]
    assert r.mean_cdop == pytest.approx(np.mean(per_step), rel=1e-12)
    assert min(per_step) < r.mean_cdop < max(per_step)  # the active set changes
    after = rec.time >= r.settling_time_s
    rms = math.sqrt(sum(e * e for e in rec.attitude_error_deg[after]) / after.sum())
    assert r.rms_attitude_error_deg == pytest.approx(rms, rel=1e-12)
    assert r.rms_attitude_error_deg <= r.max_attitude_error_deg
    assert r.summary()["rms_position_error_m"] == r.rms_position_error_m > 0


# ---------------------------------------------------------------------- steady states
def _hold(integral: Integral) -> ta.sim.SimResult:
    """900 s at the target 5 m above an orbit's reference point, under a constant torque."""
    q = quat_from_axis_angle([0, 0, 1], math.pi / 2)
    sc = default_scenario(
        duration=900.0,
        dynamics_step=0.1,
        initial=State(np.array([5.0, 0, 0]), np.zeros(3), q, np.zeros(3)),
        orbit=HillFrame(),
        disturbances=(ConstantTorque([0.0, 0.0, 2e-5]),),
        integral=integral,
    )
    return run(sc, ta.allocator("lp", sc.layout))


def _slowest_decay(kp: float, kd: float, ki: float, n: float, cw: bool) -> float:
    """Decay rate of the slowest mode of a linear loop (attitude, or in-plane CW)."""
    if not cw:
        return float(-np.roots([1.0, kd, kp, ki]).real.max())
    A = np.zeros((6, 6))
    A[0, 2] = A[1, 3] = A[4, 0] = A[5, 1] = 1.0
    A[2] = [3 * n * n - kp, 0.0, -kd, 2 * n, -ki, 0.0]
    A[3] = [0.0, -kp, -2 * n, -kd, 0.0, -ki]
    if ki == 0.0:
        A = A[:4, :4]
    return float(-np.linalg.eigvals(A).real.max())


@pytest.mark.slow
def test_integral_action_removes_the_offset_pd_leaves_in_orbit():
    g, orbit, T, tau = Gains(), HillFrame(), 900.0, 2e-5
    n, Jz = orbit.mean_motion, default_scenario().body.inertia[2, 2]
    wa, za, wp, zp = g.attitude_bandwidth, g.attitude_damping, g.position_bandwidth, 0.9
    # PD: J w^2 e = tau (e = 2 sin(angle / 2)); m w^2 d = m 3 n^2 (x_t + d) radially
    offset_deg = math.degrees(2 * math.asin(tau / (Jz * wa**2) / 2))
    offset_m = 3 * n**2 * 5.0 / (wp**2 - 3 * n**2)
    pd = _hold(Integral())
    # what is left of the start-up transient: the slowest closed-loop mode after T
    left_a = math.exp(-_slowest_decay(wa**2, 2 * za * wa, 0.0, n, cw=False) * T)
    left_p = math.exp(-_slowest_decay(wp**2, 2 * zp * wp, 0.0, n, cw=True) * T)
    assert pd.final_attitude_error_deg == pytest.approx(offset_deg, rel=10 * left_a + 1e-9)
    assert pd.final_position_error_m == pytest.approx(offset_m, rel=10 * left_p)
    pa, pp = 0.02, 0.01
    pid = _hold(Integral(attitude_rate=pa, position_rate=pp))
    kp_a, kd_a, ki_a = wa**2 + 2 * za * wa * pa, 2 * za * wa + pa, wa**2 * pa
    kp_p, kd_p, ki_p = wp**2 + 2 * zp * wp * pp, 2 * zp * wp + pp, wp**2 * pp
    decay_a = math.exp(-_slowest_decay(kp_a, kd_a, ki_a, n, cw=False) * T)
    decay_p = math.exp(-_slowest_decay(kp_p, kd_p, ki_p, n, cw=True) * T)
    assert pid.final_attitude_error_deg < 10 * decay_a * offset_deg
    assert pid.final_position_error_m < 10 * decay_p * offset_m
    assert pid.final_position_error_m < 0.01 * pd.final_position_error_m


# ---------------------------------------------------------------------- checks
def test_scenarios_refuse_models_of_the_wrong_kind():
    with pytest.raises(ConfigError, match="errors: expected ExecutionErrors or None"):
        default_scenario(errors=0.1)
    with pytest.raises(ConfigError, match="disturbances\\[0\\]: expected ConstantTorque"):
        default_scenario(disturbances=("drag",))
    with pytest.raises(ConfigError, match="its orbit \\(radius, mu\\) differs"):
        default_scenario(orbit=HillFrame(), disturbances=(GravityGradient(HillFrame(7e6)),))
    with pytest.raises(ConfigError, match="feedforward: expected True or False"):
        default_scenario(feedforward="yes")
    ok = default_scenario(disturbances=[ConstantForce([1e-4, 0, 0])])
    assert isinstance(ok.disturbances, tuple) and ok.environment is not None
    assert default_scenario().environment is None


def test_the_table_names_the_plant_models(tmp_path, capsys):
    sc = load_scenario(_write(tmp_path, FULL))
    lines = describe_models(sc)
    assert lines[0].startswith("orbit: cw, radius 6878137 m")
    assert "execution errors: sigma 0.001 N, relative 0.01, angle 0.002 rad, seed 7" in lines
    assert main(["simulate", str(_write(tmp_path, FULL)), "--format", "table"]) == 0
    out = capsys.readouterr().out
    for text in ("disturbance: gravity gradient", "thruster response: rise 0.01 s", "seed 3"):
        assert text in out


BAD = [
    ("[orbit]\nradius = -1.0\n", "orbit: radius: must be > 0"),
    ("[orbit]\nradius = 'far'\n", "orbit: radius: expected a number, found text"),
    ("[orbit]\nmu = 0\n", "orbit: mu: must be > 0"),
    (
        "[orbit]\nmodel = 'kepler'\n",
        "orbit: model: unknown 'kepler'; use one of 'cw', 'nonlinear'",
    ),
    ("[orbit]\nmean_motion = -0.001\n", "orbit: mean_motion: must be > 0"),
    (
        "[orbit]\nradius = 7e6\nmean_motion = 0.001\n",
        "orbit: give radius or mean_motion, not both",
    ),
    ("[orbit]\nradious = 7e6\n", "orbit: unknown key 'radious'; did you mean 'radius'"),
    ("orbit = 3\n", "orbit: expected a table"),
    ("[disturbances]\nkind = 'torque'\n", "disturbances: expected a list of [[disturbances]]"),
    ("[[disturbances]]\ntorque = [0, 0, 1e-5]\n", "disturbances #1: expected a table with a kind"),
    ("[[disturbances]]\nkind = 'drag'\n", "disturbances #1: kind: unknown 'drag'; use one of"),
    ("[[disturbances]]\nkind = 'torque'\n", "disturbances #1: missing field 'torque'"),
    (
        "[[disturbances]]\nkind = 'torque'\ntorque = [0, 1e-5]\n",
        "disturbances #1: torque: expected 3 numbers",
    ),
    (
        "[[disturbances]]\nkind = 'torque'\nforce = [0, 0, 1e-5]\n",
        "disturbances #1 (torque): unknown key 'force'",
    ),
    (
        "[[disturbances]]\nkind = 'force'\nforce = [1e-4, 0, 0]\nframe = 'hill'\n",
        "disturbances #1: frame: unknown 'hill'; use one of 'translation', 'body'",
    ),
    (
        "[[disturbances]]\nkind = 'gravity_gradient'\n",
        "disturbances #1: kind 'gravity_gradient' needs the orbit; add an [orbit] table",
    ),
    (
        "[orbit]\n[[disturbances]]\nkind = 'gravity_gradient'\n"
        "[[disturbances]]\nkind = 'gravity_gradient'\n",
        "disturbances: give kind 'gravity_gradient' at most once",
    ),
    ("[errors]\nsigma = -1e-3\n", "errors: sigma: must be >= 0"),
    ("[errors]\nrelative = 'one'\n", "errors: relative: expected a number, found text"),
    ("[errors]\nangle = 2.0\n", "errors: angle: at most pi/2 rad"),
    ("[errors]\nseed = -1\n", "errors: seed: must be an integer >= 0"),
    ("[errors]\nseed = 1.5\n", "errors: seed: expected an integer >= 0, found float"),
    ("[errors]\nsigma_n = 1e-3\n", "errors: unknown key 'sigma_n'; did you mean 'sigma'"),
    ("[response]\nrise_time = -0.01\n", "response: rise_time: must be >= 0"),
    ("[response]\nfall_time = inf\n", "response: fall_time: must be a finite number"),
    ("[response]\nmin_impulse_bit = -1e-5\n", "response: min_impulse_bit: must be >= 0"),
    ("[response]\nrise = 0.01\n", "response: unknown key 'rise'; did you mean 'rise_time'"),
    ("[sensors]\nattitude = -1e-4\n", "sensors: attitude: must be >= 0"),
    ("[sensors]\nrate = 'low'\n", "sensors: rate: expected a number, found text"),
    ("[sensors]\nposition = nan\n", "sensors: position: must be a finite number"),
    ("[sensors]\nvelocity = -1\n", "sensors: velocity: must be >= 0"),
    ("[sensors]\nseed = true\n", "sensors: seed: expected an integer >= 0, found"),
    ("[controller]\nattitude_rate = -0.01\n", "controller: attitude_rate: must be >= 0"),
    ("[controller]\nposition_rate = 'fast'\n", "controller: position_rate: expected a number"),
    ("[controller]\nattitude_window_deg = -1\n", "controller: attitude_window_deg: must be >= 0"),
    ("[controller]\nposition_window_m = inf\n", "controller: position_window_m: must be a finite"),
    ("[controller]\nfeedforward = 1\n", "controller: feedforward: expected true or false"),
    ("[controller]\nfeed_forward = true\n", "did you mean 'feedforward'"),
]


@pytest.mark.parametrize(("text", "expect"), BAD, ids=[e for _, e in BAD])
def test_bad_plant_keys_get_one_line_naming_file_key_and_fix(tmp_path, capsys, text, expect):
    path = _write(tmp_path, text)
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    assert f"{path}: " in err and expect in err, err
    with pytest.raises(ConfigError, match=re.escape(expect)):
        load_scenario(path)

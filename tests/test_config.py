import numpy as np
import pytest
from conftest import PAPER_A, PAPER_B, random_layout
from hypothesis import given, settings
from hypothesis import strategies as st

import thrustalloc as ta


def test_paper16_reproduces_the_papers_A_and_B_exactly(paper16):
    assert paper16.n == 16
    np.testing.assert_array_equal(paper16.A, PAPER_A)
    np.testing.assert_array_equal(paper16.B, PAPER_B)
    np.testing.assert_array_equal(paper16.D, np.vstack([PAPER_A, PAPER_B]))
    np.testing.assert_array_equal(paper16.f_max, 0.04)
    np.testing.assert_array_equal(paper16.f_min, 0.0)


def test_paper16_positions_produce_A_as_d_cross_e(paper16):
    np.testing.assert_allclose(
        np.cross(paper16.positions, paper16.directions).T, PAPER_A, atol=1e-15
    )


def test_from_matrices_round_trips_A_and_B():
    cfg = ta.ThrusterConfig.from_matrices(PAPER_A, PAPER_B, f_max=0.04)
    np.testing.assert_allclose(cfg.A, PAPER_A, atol=1e-15)
    np.testing.assert_array_equal(cfg.B, PAPER_B)
    assert cfg.names[0] == "T1" and cfg.names[-1] == "T16"


def test_from_matrices_rejects_torque_along_the_thrust():
    A = PAPER_A.copy()
    A[0, 0] = 0.1  # thruster 1 pushes along x: no position gives torque about x
    with pytest.raises(ta.ConfigError, match="'T1'.*along its direction"):
        ta.ThrusterConfig.from_matrices(A, PAPER_B, f_max=0.04)


def test_config_is_immutable(paper16):
    with pytest.raises(ValueError, match="read-only"):
        paper16.D[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        paper16.positions[0, 0] = 1.0
    with pytest.raises(AttributeError, match="com"):
        paper16.com = np.ones(3)


def test_subset_without_and_with_com_return_new_configs(paper16):
    sub = paper16.subset(["T3", "T1"])
    assert sub.names == ("T3", "T1")
    np.testing.assert_array_equal(sub.D, paper16.D[:, [2, 0]])
    rest = paper16.without(["T1", 4])
    assert rest.n == 14 and "T1" not in rest.names and "T5" not in rest.names
    moved = paper16.with_com([0.1, 0.0, 0.0])
    np.testing.assert_array_equal(moved.B, paper16.B)
    np.testing.assert_allclose(
        moved.A, np.cross(paper16.positions - [0.1, 0, 0], paper16.directions).T
    )
    assert paper16.com.tolist() == [0.0, 0.0, 0.0]


def test_unknown_thruster_names_the_valid_ones(paper16):
    with pytest.raises(ta.ConfigError, match="'T99'.*T1, T2"):
        paper16.without(["T99"])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 20))
def test_eq14_adding_a_thruster_adds_its_column_norm(seed, n):
    rng = np.random.default_rng(seed)
    cfg = random_layout(rng, n)
    i = int(rng.integers(n))
    rest = [j for j in range(n) if j != i]
    h = cfg.D[:, i]
    assert ta.cdop(cfg) ** 2 == pytest.approx(ta.cdop(cfg, rest) ** 2 + h @ h, rel=1e-12)
    assert ta.cdop(cfg) > ta.cdop(cfg, rest)


def test_cdop_equals_sqrt_trace_DDt_and_is_invariant_under_rotation():
    rng = np.random.default_rng(3)
    cfg = random_layout(rng, 12)
    assert ta.cdop(cfg) == pytest.approx(np.sqrt(np.trace(cfg.D @ cfg.D.T)), rel=1e-14)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = ta.ThrusterConfig(
        names=cfg.names,
        positions=cfg.positions @ q.T,
        directions=cfg.directions @ q.T,
        f_max=cfg.f_max,
    )
    assert ta.cdop(rot) == pytest.approx(ta.cdop(cfg), rel=1e-12)


def test_cdop_changes_when_the_origin_moves():
    rng = np.random.default_rng(4)
    cfg = random_layout(rng, 12)
    assert abs(ta.cdop(cfg.with_com([0.3, -0.2, 0.1])) - ta.cdop(cfg)) > 1e-3


def test_check_wrench_rejects_wrong_shape_and_nan(paper16):
    with pytest.raises(ValueError, match=r"expected shape \(6,\).*found shape \(5,\)"):
        paper16.check_wrench(np.zeros(5))
    with pytest.raises(ta.DemandError, match="finite"):
        paper16.check_wrench([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ta.DemandError, match="finite"):
        paper16.check_wrench([0, 0, np.inf, 0, 0, 0])

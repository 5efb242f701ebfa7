"""Allocator options: one name for per-thruster weights, the former name deprecated."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import qp_reference

import thrustalloc as ta
from thrustalloc.allocators import get_allocator_class
from thrustalloc.allocators._solved import wrench_weights
from thrustalloc.allocators.failed import failed_allocator
from thrustalloc.solvers import QP

WEIGHTS = np.linspace(0.5, 2.0, 16)


def test_every_allocator_with_per_thruster_weights_calls_them_weights():
    for name in ta.available_allocators():
        names = get_allocator_class(name).option_names()
        assert "thrust_weights" not in names, name
        if name in ("lp", "qp"):
            assert "weights" in names, name
    assert get_allocator_class("qp").renamed_options == {"thrust_weights": "weights"}


def test_qp_weights_are_the_regularisation_weights(paper16, table1):
    """Against quadprog called directly on the objective qp states, with W_u = weights."""
    cfg = paper16
    qp = ta.allocator("qp", cfg, weights=WEIGHTS)
    plain = ta.allocator("qp", cfg)
    wv = wrench_weights(cfg)
    f_ref = cfg.f_max.max()
    M = (wv / f_ref)[:, None] * cfg.D * cfg.f_max
    P = 2.0 * (M.T @ M + 1e-6 * np.diag(WEIGHTS**2))
    moved = 0
    for C in table1.wrenches:
        q = -2.0 * M.T @ (wv * C / f_ref)
        problem = QP(0.5 * (P + P.T), q, lb=cfg.f_min / cfg.f_max, ub=np.ones(cfg.n))
        ref = qp_reference(problem) * cfg.f_max
        got = qp.allocate(C).thrusts
        np.testing.assert_allclose(got / cfg.f_max, ref / cfg.f_max, atol=1e-6)
        moved += np.abs(got - plain.allocate(C).thrusts).max() > 1e-4 * cfg.f_max.max()
    assert moved  # the weights change the answer


def test_thrust_weights_is_taken_with_a_deprecation_warning(paper16, table1):
    with pytest.warns(DeprecationWarning, match="thrust_weights is deprecated.*use weights") as w:
        old = ta.allocator("qp", paper16, thrust_weights=WEIGHTS)
    assert w[0].filename == __file__  # the caller's line, not thrustalloc's
    new = ta.allocator("qp", paper16, weights=WEIGHTS)
    assert dict(old.options) == dict(new.options)
    assert old.options["weights"] == tuple(WEIGHTS) and "thrust_weights" not in old.options
    for C in table1.wrenches:
        np.testing.assert_array_equal(old.allocate(C).thrusts, new.allocate(C).thrusts)
    with pytest.warns(DeprecationWarning, match="use weights"):
        assert old.thrust_weights == new.weights
    clone = pickle.loads(pickle.dumps(old))  # rebuilt with weights=: no warning
    fresh = ta.allocator("qp", paper16, weights=WEIGHTS)
    np.testing.assert_array_equal(clone.allocate(C).thrusts, fresh.allocate(C).thrusts)


def test_weights_and_thrust_weights_together_are_an_option_error(paper16):
    with pytest.raises(ta.OptionError, match="not both weights and thrust_weights"):
        ta.allocator("qp", paper16, weights=WEIGHTS, thrust_weights=WEIGHTS)


def test_bad_qp_weights_name_the_option(paper16):
    with pytest.raises(ta.OptionError, match="weights: expected 16 positive finite numbers"):
        ta.allocator("qp", paper16, weights=np.zeros(16))


def test_failed_allocator_cuts_qp_weights_to_the_working_thrusters(paper16):
    alloc = failed_allocator("qp", paper16, ["T1"], weights=WEIGHTS)
    assert alloc.options["weights"] == tuple(WEIGHTS)
    assert alloc.inner.options["weights"] == tuple(WEIGHTS[1:])

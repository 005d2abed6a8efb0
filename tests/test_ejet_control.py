"""Closed-form hybrid control model of the e-jet ejection (Spiegel Thm 3.1 on the Sec. 2.2
automaton, control rate 50 us) against the 100 ns truth, and its explicit lifted inverse."""

import casadi as ca
import numpy as np
import pytest

from sim_plants.ejet.control import EjetControlModel
from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.setup import nominal_pulse
from sim_plants.ejet.truth import TruthSimulator

N, T = 293, 5e-5


@pytest.fixture(scope="module")
def p():
    return EjetParams.from_file()


@pytest.fixture(scope="module")
def model(p):
    return EjetControlModel(p, T, N)


@pytest.fixture(scope="module")
def u0(p):
    return nominal_pulse(p, N)


def _locations(model, u):
    x, locs = model.x0.copy(), []
    for k in range(u.size - 1):
        locs.append(int(model.location(x)))
        x = np.asarray(model.step(x, u[k], 0)).ravel()
    return np.array(locs)


def test_selectors_pick_the_location_from_meniscus_and_latch(p, model):
    x = model.x0.copy()
    assert int(model.location(x)) == 1
    x[0] = p.h_star  # on the hyperplane: H(0) = 1 -> still build-up
    assert int(model.location(x)) == 1
    x[0] = p.h_star - 1e-9
    assert int(model.location(x)) == 2
    x[4] = 1.0
    assert int(model.location(x)) == 2
    x[0] = p.h_eq
    assert int(model.location(x)) == 3


def test_relative_degree_two_in_every_location(model, u0):
    x, u = ca.SX.sym("x", model.n_x), ca.SX.sym("u")
    x1 = model.step(x, u, 0)
    assert not ca.depends_on(model.output(x1), u)  # V(k+1) does not see u(k)
    assert ca.depends_on(model.output(model.step(x1, 0.0, 0)), u)
    lifted = model.lifted_model()
    J = lifted.jacobian(lifted.lifting.input(u0))
    assert np.allclose(J, np.tril(J), rtol=0, atol=0)  # causal
    assert np.all(np.abs(np.diag(J)) > 0)  # no dead input: d V(k+2) / d u(k) != 0 in all locations
    assert set(_locations(model, u0)) == {1, 2, 3}


def test_model_follows_the_truth_under_the_nominal_pulse(p, model, u0):
    truth = TruthSimulator(p, N).simulate(u0 + p.V_l**2)
    y = model.lifted_model().simulate(u0)
    err = np.sqrt(np.mean((y - truth.volume) ** 2)) / np.sqrt(np.mean(truth.volume**2))
    assert err < 0.06  # forward-Euler control model at 50 us vs RK4 at 100 ns
    locs = _locations(model, u0)
    for q in (2, 3):
        assert abs(np.argmax(locs == q) - np.argmax(truth.location == q)) <= 2


def test_lifted_inverse_inverts_the_lifted_model(model, u0):
    G, Gi = model.lifted_model(), model.lifted_inverse()
    u_l = G.lifting.input(u0) * (1 + 0.02 * np.sin(np.arange(N - 2) / 7.0))
    y_l = G.value(u_l)
    assert np.allclose(Gi.value(y_l), u_l, rtol=1e-8, atol=1e-6 * np.max(np.abs(u_l)))
    # and its Jacobian is the inverse of the model's there (d g^-1 / d y = (d g / d u)^-1)
    v = np.random.default_rng(0).standard_normal(N - 2)
    Jv = G.jvp(u_l, v)
    assert np.allclose(Gi.jvp(y_l, Jv), v, rtol=1e-5, atol=1e-6 * np.max(np.abs(v)))

"""Lifted models (Spiegel eq. 3.8-3.14): the shift, O(N) products vs the dense oracle,
the relative degree, bad input."""

import casadi as ca
import numpy as np
import pytest

from ilc_core.law import LawError
from ilc_core.nonlinear import CasadiLiftedModel, Lifting, RelativeDegreeError, find_relative_degree


def _toy_step(mu):
    """A time-varying nonlinear chain x1 <- x2 <- ... <- u of relative degree mu."""
    x, u, p = ca.MX.sym("x", 3), ca.MX.sym("u"), ca.MX.sym("p", 1)
    nxt = [0.5 * x[0] + 0.2 * ca.sin(x[1]) + (1 + p[0]) * (u if mu == 1 else 0),
           0.3 * x[1] + 0.1 * x[0] ** 2 + (ca.atan(u) + u if mu == 2 else 0),
           0.2 * x[2] + (u + 0.1 * u**3 if mu == 3 else 0)]
    if mu == 3:
        nxt[1] = nxt[1] + x[2]
    return ca.Function("toy", [x, u, p], [ca.vertcat(*nxt)]), ca.Function("h", [x], [x[0] + 0.1 * x[0] ** 2])


def test_lifting_shift_round_trip():
    lift = Lifting(10, 2)
    u, y = np.arange(10.0), np.arange(10.0) + 100
    assert lift.size == 8
    np.testing.assert_array_equal(lift.input(u), u[:8])
    np.testing.assert_array_equal(lift.output(y), y[2:])
    np.testing.assert_array_equal(lift.full_input(lift.input(u), tail=u), u)
    np.testing.assert_array_equal(lift.full_output(lift.output(y), head=y), y)
    with pytest.raises(RelativeDegreeError):
        Lifting(3, 3)


@pytest.mark.parametrize("mu", [1, 2, 3])
def test_relative_degree_is_found(mu):
    step, out = _toy_step(mu)
    assert find_relative_degree(step, out, np.zeros(3)) == mu


def test_no_relative_degree_is_a_clear_error():
    x, u, p = ca.MX.sym("x", 2), ca.MX.sym("u"), ca.MX.sym("p", 0)
    step = ca.Function("s", [x, u, p], [ca.vertcat(0.5 * x[0], 0.5 * x[1] + u)])
    out = ca.Function("h", [x], [x[0]])  # the input never reaches the output
    with pytest.raises(RelativeDegreeError, match="never depends"):
        CasadiLiftedModel(step, out, np.zeros(2), 20)
    step3, out3 = _toy_step(3)
    with pytest.raises(RelativeDegreeError, match="too short"):  # 3 samples = 2 steps < mu = 3
        CasadiLiftedModel(step3, out3, np.zeros(3), 3)


@pytest.mark.parametrize("mu", [1, 2, 3])
def test_jvp_vjp_agree_with_dense_jacobian(mu):
    step, out = _toy_step(mu)
    n = 120
    rng = np.random.default_rng(mu)
    model = CasadiLiftedModel(step, out, np.zeros(3), n, params=0.1 * rng.standard_normal((n - 1, 1)))
    assert model.relative_degree == mu and model.size == n - mu
    u, v, w = (0.5 * rng.standard_normal(model.size) for _ in range(3))
    J = model.jacobian(u)
    np.testing.assert_allclose(np.triu(J, 1), 0.0, atol=1e-14)  # causal: lower-triangular
    assert np.all(np.abs(np.diag(J)) > 0)  # shift by mu: d y(k+mu) / d u(k) != 0
    jv, wj = model.jvp(u, v), model.vjp(u, w)
    assert np.linalg.norm(jv - J @ v) <= 1e-9 * np.linalg.norm(jv)
    assert np.linalg.norm(wj - J.T @ w) <= 1e-9 * np.linalg.norm(wj)
    # the linearised-recursion Jacobian equals CasADi's symbolic one
    J_ad = np.asarray(ca.densify(ca.Function("J", [model._arg_sym], [ca.jacobian(model._out_sym, model._arg_sym)])(u)))
    assert np.linalg.norm(J - J_ad) <= 1e-12 * np.linalg.norm(J_ad)
    # and the JVP is the directional derivative of the value
    h = 1e-6
    fd = (model.value(u + h * v) - model.value(u - h * v)) / (2 * h)
    assert np.linalg.norm(fd - jv) <= 1e-6 * np.linalg.norm(jv)


def test_simulate_matches_a_plain_recursion():
    step, out = _toy_step(2)
    n = 50
    params = np.linspace(0, 1, n - 1)[:, None]
    model = CasadiLiftedModel(step, out, [0.1, -0.2, 0.0], n, params=params)
    u = np.sin(np.arange(n) * 0.3)
    x, y = ca.DM([0.1, -0.2, 0.0]), []
    for k in range(n):
        y.append(float(out(x)))
        if k < n - 1:
            x = step(x, u[k] if k < n - 2 else 0.0, params[k])
    np.testing.assert_allclose(model.simulate(u), y, rtol=1e-12, atol=1e-14)


def test_bad_input_is_rejected():
    step, out = _toy_step(1)
    model = CasadiLiftedModel(step, out, np.zeros(3), 30)
    with pytest.raises(LawError, match="samples, expected 29"):
        model.value(np.zeros(30))
    bad = np.zeros(29)
    bad[4] = np.nan
    with pytest.raises(LawError, match="non-finite"):
        model.jvp(np.zeros(29), bad)
    with pytest.raises(LawError, match="not finite"):
        model.value(np.full(29, 1e200))  # overflows inside the model


def test_singular_nominal_point_is_reported():
    x, u, p = ca.MX.sym("x", 2), ca.MX.sym("u"), ca.MX.sym("p", 0)
    step = ca.Function("s", [x, u, p], [ca.vertcat(0.5 * x[0] + x[1], u)])
    out = ca.Function("h", [x], [x[0] + x[1] ** 2])  # d y(1)/d u(0) = 2 x2 = 0 only at u = 0
    with pytest.raises(RelativeDegreeError, match="singular"):
        find_relative_degree(step, out, np.zeros(2))

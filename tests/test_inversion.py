"""Stable inversion: decoupling (A18), LTI (eq. 4.38-4.42) and Picard (eq. 4.21, 4.43-4.45)."""

import casadi as ca
import numpy as np
import pytest

from ilc_core.inversion import InversionError, LtiStableInverse, PicardStableInverse, dichotomy
from ilc_core.inversion.lti import lti_inverse_system
from ilc_core.nonlinear import RelativeDegreeError

A_APP = np.array([[-0.3, -0.79, 0.53], [0.0, 0.5, 1.0], [0.0, -0.36, 0.5]])  # App. A, eq. A.3
B_APP, C_APP = np.array([0.0, 0.0, 1.34]), np.array([0.7, 1.1, -0.74])


def _bump(n, lead=60, trail=60):
    k = np.arange(n)
    s = np.clip((k - lead) / (n - lead - trail), 0, 1)
    return np.sin(np.pi * s) ** 4


@pytest.mark.parametrize("A", [
    np.array([[0.5, 1.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 2.0]]),  # Jordan block + unstable mode
    np.diag([-3.0, 0.2, 1.5, -0.9]) + np.triu(np.ones((4, 4)), 1),
    np.array([[0.3, -1.2], [1.2, 0.3]]),  # complex pair, both outside the unit circle
])
def test_dichotomy_block_diagonalises(A):
    d = dichotomy(A)
    np.testing.assert_allclose(d.V @ d.V_inv, np.eye(A.shape[0]), atol=1e-12)
    np.testing.assert_allclose(d.V_inv @ A @ d.V, d.A_tilde, atol=1e-10)
    assert d.n_stable == np.sum(np.abs(np.linalg.eigvals(A)) < 1)
    assert np.all(np.abs(np.linalg.eigvals(d.A_s)) < 1) if d.n_stable else True
    assert np.all(np.abs(np.linalg.eigvals(d.A_u)) > 1) if d.A_u.size else True


def test_dichotomy_rejects_unit_circle():
    with pytest.raises(InversionError, match="unit circle"):
        dichotomy(np.diag([0.5, 1.0, 3.0]))


def test_lti_inverse_structure_of_appendix_a():
    Abar, Bbar, Cbar, Dbar, mu = lti_inverse_system(A_APP, B_APP, C_APP)
    assert mu == 1 and 1 / Dbar == pytest.approx(-0.9916, abs=1e-4)  # CB = -0.9916
    zeros = np.sort(np.abs(np.linalg.eigvals(Abar)))
    np.testing.assert_allclose(zeros, [0.0, 0.2025, 1.9853], atol=1e-4)  # extraction Sec. 3.6


def test_no_relative_degree_in_lti_inverse():
    with pytest.raises(RelativeDegreeError):
        lti_inverse_system(np.eye(2) * 0.5, [1.0, 0.0], [0.0, 1.0])


def _simulate(A, B, C, u):
    x, y = np.zeros(A.shape[0]), []
    for uk in u:
        y.append(C @ x)
        x = A @ x + B * uk
    return np.array(y)


@pytest.mark.parametrize("terminal", ["beyond", "at"])
def test_lti_stable_inverse_reproduces_the_reference(terminal):
    n = 300
    r = _bump(n)
    inv = LtiStableInverse(A_APP, B_APP, C_APP, n, terminal=terminal)
    u = inv.lifting.full_input(inv.value(inv.lifting.output(r)))
    y = _simulate(A_APP, B_APP, C_APP, u)
    assert np.max(np.abs(y - r)) < 1e-12  # bounded non-causal input, exact on this horizon
    assert np.max(np.abs(u)) < 10.0
    # Ch. 4 convention (A20): forcing the whole state to 0 at k = 0 costs ~ |z_u|^-lead at the start
    inv0 = LtiStableInverse(A_APP, B_APP, C_APP, n, terminal=terminal, zero_initial=True)
    y0 = _simulate(A_APP, B_APP, C_APP, inv0.lifting.full_input(inv0.value(r[1:])))
    assert np.max(np.abs(y0 - r)) < 1e-12
    r_early = _bump(n, lead=3)  # no leading zeros: the forced zero shows
    y1 = _simulate(A_APP, B_APP, C_APP, inv0.lifting.full_input(inv0.value(r_early[1:])))
    assert np.max(np.abs(y1 - r_early)) > 1e3 * np.max(np.abs(y0 - r))


@pytest.mark.parametrize("terminal", ["beyond", "at"])
@pytest.mark.parametrize("zero_initial", [False, True])
def test_lti_inverse_products_agree_with_dense(terminal, zero_initial):
    n = 200
    inv = LtiStableInverse(A_APP, B_APP, C_APP, n, terminal=terminal, zero_initial=zero_initial)
    rng = np.random.default_rng(1)
    y, v, w = (rng.standard_normal(n - 1) for _ in range(3))
    J = inv.jacobian(y)
    assert np.linalg.norm(inv.jvp(y, v) - J @ v) <= 1e-9 * np.linalg.norm(J @ v)
    assert np.linalg.norm(inv.vjp(y, w) - J.T @ w) <= 1e-9 * np.linalg.norm(J.T @ w)
    np.testing.assert_allclose(inv.value(y), J @ y, rtol=1e-12, atol=1e-12)


def _linear_inverse_functions(A, B, C):
    Abar, Bbar, Cbar, Dbar, mu = lti_inverse_system(A, B, C)
    e, Y, p = ca.MX.sym("e", A.shape[0]), ca.MX.sym("Y", mu + 1), ca.MX.sym("p", 0)
    return (ca.Function("fe", [e, Y, p], [ca.mtimes(ca.DM(Abar), e) + ca.DM(Bbar) * Y[mu]]),
            ca.Function("fu", [e, Y, p], [ca.mtimes(ca.DM(Cbar), e) + Dbar * Y[mu]]), mu)


@pytest.mark.parametrize("terminal", ["beyond", "at"])
def test_picard_on_a_linear_model_equals_lti_stable_inversion(terminal):
    n = 150
    f_eta, f_u, mu = _linear_inverse_functions(A_APP, B_APP, C_APP)
    pic = PicardStableInverse(f_eta, f_u, n, mu, terminal=terminal)
    lti = LtiStableInverse(A_APP, B_APP, C_APP, n, terminal=terminal, zero_initial=True)
    y = _bump(n)[1:]
    np.testing.assert_allclose(pic.value(y), lti.value(y), rtol=0, atol=1e-12)


def _nonlinear_normal_form():
    """A 2-state inverse with one stable and one unstable mode and a mild nonlinearity."""
    T = np.array([[1.0, 0.4], [-0.3, 1.0]])
    A = T @ np.diag([0.6, 1.7]) @ np.linalg.inv(T)
    e, Y, p = ca.MX.sym("e", 2), ca.MX.sym("Y", 3), ca.MX.sym("p", 1)
    nxt = ca.mtimes(ca.DM(A), e) + ca.DM([0.5, 1.0]) * Y[2] + 0.2 * ca.vertcat(ca.sin(e[1]) * Y[0], e[0] ** 2)
    u = 2.0 * Y[2] - Y[1] + e[0] + 0.3 * e[1] * Y[1] + p[0]
    return ca.Function("fe", [e, Y, p], [nxt]), ca.Function("fu", [e, Y, p], [u]), A


def _literal_picard(f_eta, f_u, A, y_l, mu, params, warm, m_final):
    """Eq. 4.43-4.45 with the literal double sum of eq. 4.44 (phi of eq. 4.12)."""
    M = y_l.size
    d = dichotomy(A)
    ns = d.n_stable
    yf = np.concatenate([np.zeros(mu), y_l, np.zeros(mu)])
    Y = [yf[k : k + mu + 1] for k in range(M)]

    def phi(k):
        out = np.zeros_like(d.A_tilde)
        if k >= 0:
            out[:ns, :ns] = np.linalg.matrix_power(d.A_s, k)
        else:
            out[ns:, ns:] = -np.linalg.matrix_power(d.A_u, k)
        return out

    eta_t = (d.V_inv @ warm.T).T
    eta_t[0] = 0.0
    for _ in range(m_final):
        w = [d.V_inv @ np.asarray(f_eta(d.V @ eta_t[j], Y[j], params[j])).ravel() - d.A_tilde @ eta_t[j]
             for j in range(M)]
        new = np.zeros_like(eta_t)
        for k in range(1, M):
            new[k] = sum(phi(k - kap) @ w[kap - 1] for kap in range(1, M + 1))
        eta_t = new
    return np.array([float(f_u(d.V @ eta_t[k], Y[k], params[k])) for k in range(M)])


@pytest.mark.parametrize("m_final", [1, 2])
def test_picard_recursion_equals_the_literal_double_sum(m_final):
    f_eta, f_u, A = _nonlinear_normal_form()
    n, mu = 60, 2
    M = n - mu
    rng = np.random.default_rng(2)
    params = 0.01 * rng.standard_normal((M, 1))
    warm = 0.05 * rng.standard_normal((M, 2))
    y_l = 0.3 * _bump(n, 10, 10)[mu:]
    inv = PicardStableInverse(f_eta, f_u, n, mu, params=params, warm_start=warm, m_final=m_final)
    np.testing.assert_allclose(inv.dich.A_tilde, dichotomy(A).A_tilde, atol=1e-12)  # eq. 4.8 at eta = 0, Y = 0
    want = _literal_picard(f_eta, f_u, A, y_l, mu, params, warm, m_final)
    np.testing.assert_allclose(inv.value(y_l), want, rtol=1e-10, atol=1e-12)


def test_picard_iterates_converge_to_the_inverse_dynamics():
    f_eta, f_u, _ = _nonlinear_normal_form()
    n, mu = 120, 2
    y_l = 0.3 * _bump(n, 30, 30)[mu:]
    values = [PicardStableInverse(f_eta, f_u, n, mu, m_final=m).value(y_l) for m in (1, 2, 3, 6)]
    steps = [np.max(np.abs(values[i + 1] - values[i])) for i in range(3)]
    assert steps[1] < 0.5 * steps[0] and steps[2] < 0.5 * steps[1]  # contraction (Thm 4.1, eq. 4.35)


def test_picard_products_agree_with_dense():
    f_eta, f_u, _ = _nonlinear_normal_form()
    n = 100
    inv = PicardStableInverse(f_eta, f_u, n, 2, m_final=2)
    rng = np.random.default_rng(3)
    y, v, w = 0.3 * _bump(n)[2:], rng.standard_normal(n - 2), rng.standard_normal(n - 2)
    J = inv.jacobian(y)
    assert np.linalg.norm(inv.jvp(y, v) - J @ v) <= 1e-9 * np.linalg.norm(J @ v)
    assert np.linalg.norm(inv.vjp(y, w) - J.T @ w) <= 1e-9 * np.linalg.norm(J.T @ w)


def test_picard_guard_and_unit_circle_errors():
    f_eta, f_u, _ = _nonlinear_normal_form()
    e, Y, p = ca.MX.sym("e", 2), ca.MX.sym("Y", 3), ca.MX.sym("p", 1)
    guard = ca.Function("g", [e, Y, p], [0.2 - ca.fabs(Y[0])])
    inv = PicardStableInverse(f_eta, f_u, 50, 2, guard=guard, guard_message="output above 0.2")
    inv.value(np.full(48, 0.1))
    with pytest.raises(InversionError, match="output above 0.2"):
        inv.jvp(np.full(48, 0.3), np.ones(48))
    marginal = ca.Function("fe", [e, Y, p], [ca.vertcat(e[0] + Y[2], 0.5 * e[1])])
    with pytest.raises(InversionError, match="unit circle"):
        PicardStableInverse(marginal, f_u, 50, 2)


def test_picard_without_zero_dynamics_is_the_exact_inverse():
    # y(k+2) = 2 y(k+1) - y(k) + Ts^2 (u(k) - y(k)^3): n_eta = 0, the inverse is explicit (4.4)
    Ts, n = 0.1, 60
    e, Y, p = ca.MX.sym("e", 0), ca.MX.sym("Y", 3), ca.MX.sym("p", 0)
    f_eta = ca.Function("fe", [e, Y, p], [ca.MX(0, 1)])
    f_u = ca.Function("fu", [e, Y, p], [(Y[2] - 2 * Y[1] + Y[0]) / Ts**2 + Y[0] ** 3])
    inv = PicardStableInverse(f_eta, f_u, n, 2)
    r = 0.5 * _bump(n, 5, 5)
    u = inv.value(r[2:])
    y = np.zeros(n)
    for k in range(n - 2):
        y[k + 2] = 2 * y[k + 1] - y[k] + Ts**2 * (u[k] - y[k] ** 3)
    np.testing.assert_allclose(y, r, atol=1e-12)

"""Time-varying Gaussian Q (Bristow eq. 9, 11), WVD (12), F (13), STEN (14), update (15), certificates.

Numbers in the extraction's tables (T = 1 ms surrogate values, §2.4 and §4.5) are the
extraction's own derivations, not the paper's; they are reproduced here with stated tolerances.
"""

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from ilc_core.law import LawError
from ilc_core.lifted import LiftedLTI
from ilc_core.qfilter import TimeVaryingQ, default_width, gaussian_taps
from ilc_core.qfilter.adaptation import short_time_error_norm, update_bandwidth
from ilc_core.qfilter.certificates import (
    IterationOperator,
    dwell_time_bound,
    eigenvalue_margin,
    lyapunov_certificate,
    power_norm,
    set_dwell_time_bound,
    spectral_radius,
)
from ilc_core.qfilter.wvd import bounding_function, bounding_rows, frequency_grid, lag_half_width, wigner_ville

T = 1e-3
TWO_PI = 2 * math.pi


def surrogate(n, wn=TWO_PI * 20, zeta=0.7):
    num, den, _ = cont2discrete(([wn**2], [1, 2 * zeta * wn, wn**2]), T, "zoh")
    return LiftedLTI.from_transfer_function(num.ravel(), den, n, T)


def response(taps, lags, theta):
    return np.sum(taps * np.exp(-1j * theta * lags))


# --- eq. (11) ---------------------------------------------------------------------------------
def test_gaussian_weights_sum_to_one_and_limits():
    omega = np.array([0.0, 3.0, TWO_PI * 5, TWO_PI * 50, math.pi / T])
    for causal in (True, False):
        np.testing.assert_allclose(gaussian_taps(omega, T, 100, causal).sum(axis=1), 1.0, rtol=1e-12)
    assert gaussian_taps([0.0], T, 100)[0] == pytest.approx(np.full(101, 1 / 101))
    assert 1 / 101 == pytest.approx(0.0099010, abs=1e-7)
    q0 = [gaussian_taps([hz * TWO_PI], T, 20)[0, 0] for hz in (50, 200, 500, 5000)]
    assert np.all(np.diff(q0) > 0) and q0[-1] == pytest.approx(1.0, abs=1e-15)  # Omega -> inf: Q -> I
    q_top = TimeVaryingQ(math.pi / T, T, 20, n_samples=50).matrix()  # highest allowed Omega = pi/T
    np.testing.assert_allclose(q_top, np.eye(50), atol=1e-3)


@pytest.mark.parametrize("hz,m,q0,ratio", [(2, 375, 0.01197, 1.705), (5, 150, 0.02966, 1.699),
                                           (10, 75, 0.05846, 1.688), (50, 15, 0.26168, 1.621)])
def test_extraction_table_one_sided(hz, m, q0, ratio):
    omega = TWO_PI * hz
    assert default_width(T, omega) == m
    taps = gaussian_taps([omega], T, m)[0]
    assert taps[0] == pytest.approx(q0, abs=1e-5)
    lags = np.arange(m + 1)
    w = np.linspace(omega, 2.5 * omega, 4000)
    mag = np.abs([response(taps, lags, x * T) for x in w])
    w3 = w[np.argmin(np.abs(mag - 2**-0.5))]
    assert w3 / omega == pytest.approx(ratio, abs=0.005)


@pytest.mark.parametrize("hz", [2, 10, 50])
def test_two_sided_gaussian_is_minus_3db_at_omega(hz):
    omega = TWO_PI * hz
    m = default_width(T, omega)
    taps = gaussian_taps([omega], T, m, causal=False)[0]
    h = response(taps, np.arange(-m, m + 1), omega * T)
    assert abs(h.imag) < 1e-12  # zero phase
    assert abs(h) == pytest.approx(2**-0.5, abs=2e-4)


@pytest.mark.parametrize("causal", [True, False])
def test_banded_products_match_dense(causal):
    rng = np.random.default_rng(3)
    omega = rng.uniform(0, math.pi / T, 120)
    q = TimeVaryingQ(omega, T, 25, causal)
    dense = q.matrix()
    assert q.taps.shape == (120, 26 if causal else 51)  # storage O(N M)
    x = rng.standard_normal(120)
    np.testing.assert_allclose(q.apply(x), dense @ x, atol=1e-12)
    np.testing.assert_allclose(q.apply_transpose(x), dense.T @ x, atol=1e-12)
    if causal:
        assert np.all(np.triu(dense, 1) == 0)
    assert np.all(dense.sum(axis=1) <= 1 + 1e-12)  # truncated rows: ||Q||_inf <= 1
    np.testing.assert_allclose(np.diag(dense), q.diagonal())


def test_bandwidth_validation_names_omega():
    for bad in (np.full(10, -1.0), np.full(10, 1.01 * math.pi / T), np.r_[np.ones(9), np.nan], np.ones(9)):
        with pytest.raises(LawError, match="Omega"):
            TimeVaryingQ(bad, T, 5, n_samples=10)


# --- eq. (7), (10), Theorem 2, Lemma 1, Theorem 3 -----------------------------------------------
def test_diagonal_of_iteration_matrix_and_theorem_2():
    n, le = 150, np.array([5.5, -5.0])  # kp = 0.5, kd = 5 (extraction §4.5)
    model = surrogate(n)
    p0 = model.markov[0]
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = TimeVaryingQ(rng.uniform(0, math.pi / T, n), T, 30)
        a = IterationOperator(q, le, model).matrix()
        expected = q.diagonal() * (1 - le[0] * p0)
        np.testing.assert_allclose(np.diag(a), expected, rtol=1e-10)
        np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(a))), np.sort(np.abs(expected)), atol=1e-6)
        assert eigenvalue_margin(q.diagonal(), le[0], p0) < 1
        assert spectral_radius(a) == pytest.approx(eigenvalue_margin(q.diagonal(), le[0], p0), rel=1e-6)


def test_lyapunov_gamma_kappa_independent_of_eta_and_bound_holds():
    n = 80
    model = surrogate(n)
    q = TimeVaryingQ(np.linspace(TWO_PI * 5, TWO_PI * 60, n), T, 40)
    a = IterationOperator(q, [5.5, -5.0], model).matrix()
    c1, c2 = lyapunov_certificate(a, 1.0), lyapunov_certificate(a, 37.0)
    assert c1.gamma == pytest.approx(c2.gamma, rel=1e-9) and c1.kappa == pytest.approx(c2.kappa, rel=1e-9)
    assert 0 <= c1.gamma < 1 and c1.kappa >= 1
    for j in (1, 5, 20):  # eq. (30): ||A^j|| <= kappa gamma^j
        assert np.linalg.norm(np.linalg.matrix_power(a, j), 2) <= c1.kappa * c1.gamma**j * (1 + 1e-9)


def test_dwell_bound_equivalence():
    for gamma, kappa in [(0.9, 5.0), (0.99878, 18.24), (0.5, 1.15)]:
        nbar = dwell_time_bound(gamma, kappa)
        assert kappa * gamma ** (math.floor(nbar) + 1) < 1 <= kappa * gamma ** max(math.floor(nbar), 0) + 1e-12
    n = 60
    model = surrogate(n)
    certs = [lyapunov_certificate(IterationOperator(TimeVaryingQ(TWO_PI * hz, T, 20, n_samples=n),
                                                    [5.5, -5.0], model).matrix()) for hz in (5, 20, 80)]
    g, k, nbar = set_dwell_time_bound(certs)
    assert g >= max(c.gamma for c in certs) and k >= max(c.kappa for c in certs)
    assert nbar >= max(c.dwell_bound for c in certs)


@pytest.mark.parametrize("le,omega_hz,rho,norm,gamma,kappa,nstar,norm15", [
    ([5.5, -5.0], None, 0.9591, 0.999, 0.99878, 18.24, 2387, 0.982),  # kp 0.5, kd 5, Q = I
    ([21.0, -20.0], None, 0.8437, 1.167, 1.0, 9.92e4, 2.3e11, 10.07),  # kp 1, kd 20, Q = I
    ([5.5, -5.0], 5.0, 0.0291, 0.495, 0.4952, 1.151, 0.2, 0.0),  # Omega = 2 pi 5, M = 60 (truncated)
])
def test_extraction_certificate_table(le, omega_hz, rho, norm, gamma, kappa, nstar, norm15):
    # extraction §4.5 (its own surrogate: wn 2 pi 20, zeta 0.7, ZOH, T 1 ms, N 400, M 60, eta 1)
    n = 400
    model = surrogate(n)
    q = None if omega_hz is None else TimeVaryingQ(TWO_PI * omega_hz, T, 60, n_samples=n)
    op = IterationOperator(q, le, model)
    a = op.matrix()
    assert spectral_radius(a) == pytest.approx(rho, abs=2e-4)
    assert power_norm(op, 1) == pytest.approx(norm, abs=2e-3)
    cert = lyapunov_certificate(a)
    assert cert.gamma == pytest.approx(gamma, abs=6e-5) and cert.kappa == pytest.approx(kappa, rel=0.01)
    assert cert.dwell_bound == pytest.approx(nstar, rel=0.05, abs=0.01)
    assert power_norm(op, 15) == pytest.approx(norm15, rel=0.01, abs=1e-3)


def test_power_norm_lanczos_matches_dense():
    n = 300
    op = IterationOperator(TimeVaryingQ(np.linspace(30, 600, n), T, 40), [21.0, -20.0], surrogate(n))
    assert power_norm(op, 15, dense_limit=0, tol=1e-8) == pytest.approx(power_norm(op, 15), rel=1e-6)


def test_closed_form_converged_input_matches_iteration():
    n = 120
    model = surrogate(n)
    q = TimeVaryingQ(np.linspace(TWO_PI * 5, TWO_PI * 40, n), T, 30)
    op = IterationOperator(q, [5.5, -5.0], model)
    a = op.matrix()
    le = np.eye(n) * 5.5 - np.eye(n, k=-1) * 5.0
    target = np.sin(np.linspace(0, 3, n))  # y_d - d
    u_inf = np.linalg.solve(np.eye(n) - a, q.matrix() @ le @ target)  # extraction §2.1
    u = np.zeros(n)
    for _ in range(400):
        u = q.apply(u + le @ (target - model.apply(u)))  # eq. (5)
    np.testing.assert_allclose(u, u_inf, atol=1e-9 * np.abs(u_inf).max())


# --- eq. (12)-(15) ------------------------------------------------------------------------------
def test_wvd_of_cosine_peaks_at_its_frequency():
    n, f0 = 2000, 25.0
    e = np.cos(TWO_PI * f0 * T * np.arange(n))
    w = wigner_ville(e)
    grid = frequency_grid(lag_half_width(n, None), T)
    k = 1005  # cos(2 theta0 k) = 0: the DC interference term of a real cosine vanishes
    assert grid[np.argmax(w[k])] / TWO_PI == pytest.approx(f0, abs=0.05)
    wp = wigner_ville(e, pseudo_half_width=200)
    gp = frequency_grid(200, T)
    assert gp[np.argmax(wp[k])] / TWO_PI == pytest.approx(f0, abs=0.5)


def test_wvd_rows_equal_the_literal_sum():
    rng = np.random.default_rng(5)
    n = 41
    e = rng.standard_normal(n)
    w = wigner_ville(e)
    grid = frequency_grid(lag_half_width(n, None), T) * T  # rad/sample
    for k in (0, 7, 20, 40):
        taus = np.arange(-n, n + 1)
        ext = np.r_[np.zeros(2 * n), e, np.zeros(2 * n)]
        lag = ext[2 * n + k - taus] * ext[2 * n + k + taus]
        direct = (lag[None, :] * np.exp(-2j * np.outer(grid, taus))).sum(axis=1) / math.pi  # eq. (12)
        assert np.abs(direct.imag).max() < 1e-10  # W is real
        np.testing.assert_allclose(w[k], direct.real, atol=1e-10)


def test_bounding_function_rules():
    grid = np.arange(5) * 10.0
    w = np.array([[5, 4, 3, 2, 1], [0, 0, 0, 0, 0], [9, 9, 9, 9, 9], [1, 5, 1, 5, 1]], float)
    f = bounding_rows(w, 3.5, grid)
    assert f[0] == pytest.approx(10 + (4 - 3.5) / (4 - 3) * 10)  # crossing between grid points
    assert f[1] == 0.0  # W < c everywhere
    assert f[2] == 40.0  # W >= c everywhere: band top
    assert f[3] == pytest.approx(30 + (5 - 3.5) / (5 - 1) * 10)  # highest crossing
    e = np.cos(TWO_PI * 40 * T * np.arange(600))
    fb = bounding_function(e, 1.0, T, pseudo_half_width=100)
    assert np.median(fb[100:500]) == pytest.approx(TWO_PI * 40, rel=0.15)


def test_sten_literal_normalisation():
    s = short_time_error_norm(np.ones(50), 5)
    assert s[25] == pytest.approx(11 / 10)  # 2 N_S + 1 terms over 2 N_S
    assert s[0] == pytest.approx(6 / 10)  # zero padding outside the trial


def test_update_sign_table_and_first_update():
    n = 4
    om, om_prev = np.array([20.0, 20.0, 10.0, 10.0]), np.array([10.0, 10.0, 20.0, 20.0])
    s, s_prev = np.array([2.0, 1.0, 1.0, 2.0]), np.array([1.0, 2.0, 2.0, 1.0])
    f = np.full(n, 4.0)
    new, sign = update_bandwidth(om, om_prev, s, s_prev, f, first=False, sigma_samples=0, omega_min=0, omega_max=1e3)
    np.testing.assert_array_equal(sign, [1, -1, 1, -1])  # raised+worse, raised+better, lowered+better, ...
    np.testing.assert_allclose(new, om - sign * f * s / 2.0)
    first, _ = update_bandwidth(om, om, s, s, f, first=True, sigma_samples=0, omega_min=0, omega_max=21.0)
    np.testing.assert_allclose(first, np.minimum(om + f * s / 2.0, 21.0))  # increase, then clip
    same, sg = update_bandwidth(om, om, s, s, f, first=False, sigma_samples=0, omega_min=0, omega_max=1e3,
                                sign_at_zero=0.0)
    np.testing.assert_allclose(same, om) and np.testing.assert_array_equal(sg, 0)

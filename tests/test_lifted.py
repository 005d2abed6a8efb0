"""Lifted lower-triangular Toeplitz model (Bristow eq. 1-3) and its one-sample alignment."""

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter

from ilc_core.lifted import LiftedLTI, dense_toeplitz, toeplitz_matvec, toeplitz_rmatvec


def closed_loop(n, delay=0, wn=2 * np.pi * 20, zeta=0.7, T=1e-3):
    num, den, _ = cont2discrete(([wn**2], [1, 2 * zeta * wn, wn**2]), T, "zoh")
    den = np.concatenate([den, np.zeros(delay)])  # z^-delay extra samples of delay
    return num.ravel(), den, LiftedLTI.from_transfer_function(num.ravel(), den, n, T)


def test_markov_parameters_and_extraction_value():
    # extraction §4.5 surrogate: wn = 2pi 20, zeta 0.7, ZOH, T = 1 ms -> p(0) = 0.007443
    _, _, model = closed_loop(400)
    assert model.relative_degree == 1
    assert model.markov[0] == pytest.approx(0.007443, abs=5e-7)
    P = model.matrix()
    a, b = 17, 5
    assert P[a, b] == model.markov[a - b] and P[b, a] == 0.0


@pytest.mark.parametrize("n", [50, 3000])  # direct and FFT paths
def test_products_match_dense(n):
    rng = np.random.default_rng(1)
    c, x = rng.standard_normal(n), rng.standard_normal(n)
    T = dense_toeplitz(c, n)
    np.testing.assert_allclose(toeplitz_matvec(c, x), T @ x, atol=1e-9 * np.abs(T @ x).max())
    np.testing.assert_allclose(toeplitz_rmatvec(c, x), T.T @ x, atol=1e-9 * np.abs(T.T @ x).max())


@pytest.mark.parametrize("delay", [0, 2])
def test_alignment_matches_time_domain_simulation(delay):
    num, den, model = closed_loop(300, delay)
    assert model.relative_degree == 1 + delay
    u = np.random.default_rng(2).standard_normal(300)
    y = lfilter(np.concatenate([np.zeros(den.size - num.size), num]), den, u)
    np.testing.assert_allclose(model.simulate(u), y, atol=1e-12)
    m = model.relative_degree
    # y(k + m) = (P u)(k): the lifted product is the aligned output, eq. (2)-(3)
    np.testing.assert_allclose(model.align(y)[: 300 - m], model.apply(u)[: 300 - m], atol=1e-12)
    np.testing.assert_allclose(model.unalign(model.align(y)), np.r_[np.zeros(m), y[m:]])


def test_aligned_state_space_reproduces_markov():
    _, _, model = closed_loop(30, delay=1)
    ss = model.state_space
    x, p = np.zeros((ss.A.shape[0], 1)), []
    for i in range(30):
        ui = 1.0 if i == 0 else 0.0
        p.append(float((ss.C @ x)[0, 0] + ss.D * ui))
        x = ss.A @ x + ss.B * ui
    np.testing.assert_allclose(p, model.markov, atol=1e-14)


def test_bad_models_raise():
    with pytest.raises(ValueError, match="identically zero"):
        LiftedLTI(np.zeros(10), 10)
    with pytest.raises(ValueError, match="proper"):
        LiftedLTI.from_transfer_function([1, 0, 0], [1, 0.5], 10)

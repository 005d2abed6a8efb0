"""Norm-optimal ILC solved by a Riccati recursion, checked against the dense normal equations."""

import numpy as np
import pytest
from scipy.signal import cont2discrete

from ilc_core.law import LawError
from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.lifted import LiftedLTI

T = 1e-3


def model(n, delay=0):
    wn = 2 * np.pi * 20
    num, den, _ = cont2discrete(([wn**2], [1, 1.4 * wn, wn**2]), T, "zoh")
    return LiftedLTI.from_transfer_function(num.ravel(), np.r_[den, np.zeros(delay)], n, T)


@pytest.mark.parametrize("delay,weights", [(0, (1.0, 0.0, 1e-2)), (2, (2.0, 1e-3, 5e-2))])
def test_riccati_solution_equals_dense_normal_equations(delay, weights):
    n = 80
    m = model(n, delay)
    law = NormOptimalLaw(np.zeros(n), m, *weights)
    rng = np.random.default_rng(0)
    z, u_prev = rng.standard_normal(n), rng.standard_normal(n)
    P, W = m.matrix(), np.diag(weights[0] * m.output_weights())
    dense = np.linalg.solve(P.T @ W @ P + (weights[1] + weights[2]) * np.eye(n), P.T @ W @ z + weights[2] * u_prev)
    np.testing.assert_allclose(law.solve(z, u_prev), dense, atol=1e-10 * np.abs(dense).max())


def test_converges_monotonically_on_the_model():
    n = 400
    m = model(n)
    r = np.sin(np.linspace(0, 2 * np.pi, n)) ** 2
    law = NormOptimalLaw(r, m, 1.0, 0.0, 1e-3)
    u, norms = law.initial_input(), []
    for _ in range(8):
        y = m.simulate(u)
        norms.append(np.linalg.norm(m.align(r - y)))
        u = law.update(u, y)
    assert np.all(np.diff(norms) < 0)  # with r = 0 the lifted NO-ILC is monotone
    assert norms[-1] < 1e-3 * norms[0]


def test_bad_weights_and_inputs():
    m = model(20)
    with pytest.raises(LawError, match="weights"):
        NormOptimalLaw(np.zeros(20), m, 1.0, 0.0, 0.0)
    law = NormOptimalLaw(np.zeros(20), m)
    before = law.get_state()
    with pytest.raises(LawError, match="output y"):
        law.update(np.zeros(20), np.r_[np.zeros(19), np.inf])
    assert law.get_state() == before

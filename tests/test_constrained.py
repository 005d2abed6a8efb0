"""Constrained norm-optimal ILC: equal to the Riccati law when no limit is active, equal to a dense
cvxpy/Clarabel solve when limits are active, exactly feasible always, and better than clipping."""

import math

import cvxpy as cp
import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter

from ilc_core.law import LawError
from ilc_core.laws.constrained import ConstrainedNormOptimalLaw, balanced_realisation, enforce_limits
from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.lifted import LiftedLTI
from ilc_core.metrics import trial_metrics

T = 1e-3
# unity position loop around K / (s (0.01 s + 1)(0.002 s + 1)), K = 100 1/s (stable up to K = 600), ZOH
NUM, DEN, _ = cont2discrete(([100.0], [2e-5, 0.012, 1.0, 100.0]), T, "zoh")
NUM = NUM.ravel()
GAIN = 1.36  # max |P(e^{j theta})| of this loop (resonance peak)


def model(n, delay=0):
    return LiftedLTI.from_transfer_function(NUM, np.r_[DEN, np.zeros(delay)], n, T)


def bump(n, amplitude=1e-3):
    """Rest-to-rest move of ``amplitude`` [m] with 15 % rest at each end."""
    k = np.arange(n)
    s = np.clip((k - 0.15 * n) / (0.55 * n), 0, 1)
    return amplitude * np.sin(np.pi * s) ** 2


def truth(u, gain=1.1):
    """The truth: the model with a 10 % gain error, simulated by lfilter (independent of LiftedLTI)."""
    return gain * lfilter(NUM, DEN, u)


def actuator(u, lo, hi, rate):
    """What the plant applies: clipped to [lo, hi], then slew-limited (the first sample free)."""
    v = np.clip(u, lo, hi)
    for k in range(1, v.size):
        v[k] = min(max(v[k], v[k - 1] - rate), v[k - 1] + rate)
    return v


def feasible(u, lo, hi, rate):
    return bool(np.all(u >= lo) and np.all(u <= hi) and np.all(np.abs(np.diff(u)) <= rate))


@pytest.mark.parametrize("delay,weights", [(0, (1.0, 0.0, 1e-2 * GAIN**2)), (2, (2.0, 1e-3, 5e-2))])
def test_inactive_limits_equal_the_riccati_law(delay, weights):
    n = 300
    m = model(n, delay)
    r = bump(n)
    rng = np.random.default_rng(3)
    z, u_prev = m.align(r) + 1e-5 * rng.standard_normal(n), 1e-4 * rng.standard_normal(n)
    want = NormOptimalLaw(r, m, *weights).solve(z, u_prev)
    wide = 10 * np.max(np.abs(want))
    law = ConstrainedNormOptimalLaw(r, m, *weights, input_limits=(-wide, wide), rate_limit=wide)
    got = law.solve(z, u_prev)
    assert np.max(np.abs(got - want)) <= 1e-6 * np.max(np.abs(want))
    no_limits = ConstrainedNormOptimalLaw(r, m, *weights)
    assert np.max(np.abs(no_limits.solve(z, u_prev) - want)) <= 1e-6 * np.max(np.abs(want))


def _dense_qp(m, weights, z, u_prev, lo, hi, rate, scale):
    """The same QP with the dense lifted P, solved by cvxpy/Clarabel in variables v = u / scale.

    Returns the solution u and the scaled cost f(u) = v^T H v / 2 + g^T v.
    """
    n, (qe, r, s) = m.n_samples, weights
    P, w = m.matrix(), m.output_weights()
    c0 = qe * np.max(np.abs(z)) ** 2
    H = (qe * P.T @ (w[:, None] * P) + (r + s) * np.eye(n)) * scale**2 / c0
    g = -(qe * P.T @ (w * z) + s * u_prev) * scale / c0
    v = cp.Variable(n)
    constraints = [v <= hi / scale, v >= lo / scale, cp.abs(cp.diff(v)) <= rate / scale]
    cp.Problem(cp.Minimize(0.5 * cp.quad_form(v, cp.psd_wrap(H)) + g @ v), constraints).solve(
        solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return scale * v.value, lambda u: 0.5 * (u / scale) @ H @ (u / scale) + g @ (u / scale)


def test_active_limits_equal_a_dense_qp():
    n = 150
    m = model(n, delay=1)
    r = bump(n)
    weights = (1.0, 0.0, 1e-2 * GAIN**2)
    free = NormOptimalLaw(r, m, *weights).solve(m.align(r), np.zeros(n))
    hi, lo = 0.9 * free.max(), -0.05 * free.max()
    rate = 0.6 * np.max(np.abs(np.diff(free)))
    law = ConstrainedNormOptimalLaw(r, m, *weights, input_limits=(lo, hi), rate_limit=rate)
    rng = np.random.default_rng(0)
    u_prev = actuator(free + 1e-4 * rng.standard_normal(n), lo, hi, rate)
    z = m.align(r - truth(u_prev)) + m.apply(u_prev)
    got = law.solve(z, u_prev)
    want, cost = _dense_qp(m, weights, z, u_prev, lo, hi, rate, np.max(np.abs(free)))
    assert np.sum(np.isclose(got, hi, rtol=0, atol=1e-6 * hi)) >= 5  # the box is active ...
    assert np.sum(np.isclose(np.abs(np.diff(got)), rate, rtol=1e-5)) >= 20  # ... and so is the rate limit
    assert feasible(got, lo, hi, rate)
    assert abs(cost(got) - cost(want)) <= 1e-9 * abs(cost(want))
    # f(u) - f(u*) >= |u - u*|_H^2 / 2 on the feasible set: a 1e-9 cost gap allows ~1e-4 in u here
    assert np.linalg.norm(got - want) <= 1e-3 * np.linalg.norm(want)


def test_constrained_beats_clipped_norm_optimal_on_a_limited_plant():
    """The issue's test: limits active on the plant; the unconstrained law's input is clipped there."""
    n, trials = 600, 12
    m = model(n)
    r = bump(n)
    weights = (1.0, 0.0, 1e-2 * GAIN**2)
    free = NormOptimalLaw(r, m, *weights).solve(m.align(r), np.zeros(n))
    lo, hi, rate = -0.1 * free.max(), 0.92 * free.max(), 0.7 * np.max(np.abs(np.diff(free)))
    final = {}
    for law in (NormOptimalLaw(r, m, *weights),
                ConstrainedNormOptimalLaw(r, m, *weights, input_limits=(lo, hi), rate_limit=rate)):
        u = law.initial_input()
        for _ in range(trials):
            applied = actuator(u, lo, hi, rate)
            if law.name == "constrained":
                assert np.array_equal(applied, u)  # nothing for the plant to clip
            y = truth(applied)
            u = law.update(applied, y)
        final[law.name] = trial_metrics(r, truth(actuator(u, lo, hi, rate)))["nrmse"]
    assert final["constrained"] < 0.8 * final["norm-optimal"]


def test_returned_inputs_are_exactly_feasible_while_learning():
    n = 400
    m = model(n, delay=1)
    r = bump(n)
    lo, hi, rate = -1e-4, 8e-4, 1e-5  # the unconstrained optimum peaks at 9.6e-4 and moves 1.3e-5 per sample
    law = ConstrainedNormOptimalLaw(r, m, 1.0, 0.0, 1e-2 * GAIN**2, input_limits=(lo, hi), rate_limit=rate)
    u, errors = law.initial_input(), []
    for _ in range(8):
        y = truth(u) + 1e-7 * np.random.default_rng(len(errors)).standard_normal(n)
        errors.append(trial_metrics(r, y)["nrmse"])
        u = law.update(u, y)
        assert feasible(u, lo, hi, rate)
        assert law.last_solve["status"] in ("Solved", "AlmostSolved")
    assert np.sum(u >= hi * (1 - 1e-6)) >= 10 and np.sum(np.abs(np.diff(u)) >= rate * (1 - 1e-6)) >= 50
    assert errors[-1] < 0.1 * errors[0]


def test_enforce_limits_is_exact_and_the_identity_on_feasible_inputs():
    rng = np.random.default_rng(7)
    lo, hi, rate = -0.3, 1.7, 0.05
    for _ in range(20):
        u = np.cumsum(rng.normal(0, 0.08, 500)) + rng.normal(0, 1e-12, 500)
        v = enforce_limits(u, lo, hi, rate)
        assert feasible(v, lo, hi, rate)
        np.testing.assert_array_equal(enforce_limits(v, lo, hi, rate), v)
    ramp = np.arange(1000) * rate + 1e6  # at the rate limit, far from zero: rounding must not break it
    assert feasible(enforce_limits(ramp * (1 + 1e-15), -math.inf, math.inf, rate), -math.inf, math.inf, rate)


def test_balanced_realisation_keeps_the_markov_parameters_and_drops_hidden_states():
    ss = model(50).state_space
    A = np.block([[ss.A, np.zeros((3, 1))], [np.zeros((1, 3)), 0.5]])  # a fourth, uncontrollable mode
    B, C = np.r_[ss.B[:, 0], 0.0], np.r_[ss.C[0], 1.0]
    Ab, Bb, Cb = balanced_realisation(A, B, C, 50)
    assert Ab.shape == (3, 3)

    def markov(a, b, c):
        out, x = [], b.reshape(-1)
        for _ in range(50):
            out.append(float(c.reshape(-1) @ x))
            x = a @ x
        return np.array(out)

    want = markov(ss.A, ss.B, ss.C)
    np.testing.assert_allclose(markov(Ab, Bb, Cb), want, rtol=0, atol=1e-10 * np.max(np.abs(want)))


def test_state_round_trip_continues_identically():
    n = 200
    m = model(n)
    r = bump(n)
    kwargs = dict(input_limits=(-1e-4, 9e-4), rate_limit=1.5e-5)
    law = ConstrainedNormOptimalLaw(r, m, 1.0, 0.0, 1e-2, **kwargs)
    u = law.update(np.zeros(n), truth(np.zeros(n)))
    state = law.get_state()
    fresh = ConstrainedNormOptimalLaw(r, m, 1.0, 0.0, 1e-2, **kwargs)
    fresh.set_state(state)
    assert fresh.trial == 1
    np.testing.assert_allclose(fresh.update(u, truth(u)), law.update(u, truth(u)), rtol=0, atol=1e-12)


def test_bad_limits_weights_and_models_are_refused():
    n = 40
    m, r = model(n), bump(n)
    with pytest.raises(LawError, match="lo < hi"):
        ConstrainedNormOptimalLaw(r, m, input_limits=(1.0, -1.0))
    with pytest.raises(LawError, match="rate limit"):
        ConstrainedNormOptimalLaw(r, m, rate_limit=0.0)
    with pytest.raises(LawError, match="two numbers"):
        ConstrainedNormOptimalLaw(r, m, input_limits=("low", 1.0))
    with pytest.raises(LawError, match="weights"):
        ConstrainedNormOptimalLaw(r, m, 1.0, 0.0, 0.0)
    unstable = LiftedLTI.from_transfer_function([1.0], [1.0, -1.2], 2000, T)  # 1.2^2000 = 1e158: still finite
    with pytest.raises(LawError, match="poles"):
        ConstrainedNormOptimalLaw(np.ones(2000), unstable)
    law = ConstrainedNormOptimalLaw(r, m, input_limits=(-1.0, 1.0))
    before = law.get_state()
    with pytest.raises(LawError, match="output y"):
        law.update(np.zeros(n), np.r_[np.zeros(n - 1), np.nan])
    assert law.get_state() == before

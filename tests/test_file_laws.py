"""Every law of a plant description on a user's LTI model (ilc_core.description.laws.build_law), the FFT
Toeplitz map behind gradient ILC, and LTI stable inversion of biproper and non-minimum-phase models.

Truths are simulated with scipy.signal.lfilter on independently discretised transfer functions."""

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter

from ilc_core.description.laws import LAW_OPTIONS, build_law, parse_options
from ilc_core.inversion import LtiStableInverse
from ilc_core.law import LawError
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.lifted import dense_toeplitz
from ilc_core.lifted.toeplitz_map import ToeplitzLiftedMap
from ilc_core.lti import DiscreteLTI, ptype_monotone
from ilc_core.metrics import trial_metrics

T = 1e-3
AXIS = ([100.0], [2e-5, 0.012, 1.0, 100.0])  # unity position loop around 100 / (s (0.01 s + 1)(0.002 s + 1))
NMP = ([-80.0, 800.0], [0.0005, 0.0505, 1.55, 10.0])  # 2 (1 - s/10) / ((s/5 + 1)(s/40 + 1)(s/100 + 1))
A_APP = np.array([[-0.3, -0.79, 0.53], [0.0, 0.5, 1.0], [0.0, -0.36, 0.5]])  # Spiegel App. A, eq. A.3 (NMP)
B_APP, C_APP = np.array([0.0, 0.0, 1.34]), np.array([0.7, 1.1, -0.74])
N = 1000


def bump(n, amplitude=1e-3, lead=0.15):
    """Rest-to-rest move: ``lead`` of the trial at rest, the move over 55 %, then rest."""
    k = np.arange(n)
    s = np.clip((k - lead * n) / (0.55 * n), 0, 1)
    return amplitude * np.sin(np.pi * s) ** 2


def zoh_truth(tf, sample_time, gain=1.1):
    num, den, _ = cont2discrete(tf, sample_time, "zoh")
    return lambda u: gain * lfilter(num.ravel(), den, u)


def run(law, truth, trials):
    u, errors = law.initial_input(), []
    for _ in range(trials):
        y = truth(u)
        errors.append(trial_metrics(law.reference, y)["nrmse"])
        u = law.update(u, y)
    return np.array(errors)


@pytest.fixture(scope="module")
def axis():
    return DiscreteLTI.from_transfer_function(*AXIS, T, domain="continuous")


@pytest.mark.parametrize("law", ["norm-optimal", "constrained", "ililc", "gradient"])
def test_model_based_laws_reduce_the_error_tenfold_in_20_trials(axis, law):
    r = bump(N)
    limits = {"input_limits": (-0.01, 0.01), "rate_limit": 1e-3} if law == "constrained" else {}  # inactive
    learner = build_law(axis, r, law, **limits)
    errors = run(learner, zoh_truth(AXIS, T), 20)
    assert errors[-1] <= 0.1 * errors[0]


@pytest.mark.parametrize("law", ["ptype", "pd", "adaptive-q"])
def test_model_free_laws_fall_monotonically_over_the_first_trials(axis, law):
    learner = build_law(axis, bump(N), law)
    errors = run(learner, zoh_truth(AXIS, T), 6)
    assert np.all(np.diff(errors) < 0)
    assert errors[-1] < 0.25 * errors[0]


def test_none_repeats_and_stable_inversion_is_exact_on_the_model(axis):
    r = bump(N)
    assert np.ptp(run(build_law(axis, r, "none"), zoh_truth(AXIS, T), 3)) == 0
    errors = run(build_law(axis, r, "stable-inversion"), zoh_truth(AXIS, T, gain=1.0), 2)
    assert np.all(errors < 1e-6)


def app_a_truth(gain=1.1):
    """Appendix A plant (A.1, A.3) with an input-gain error: its impulse response C A^(k-1) B through lfilter."""
    h = np.r_[0.0, [C_APP @ np.linalg.matrix_power(A_APP, k) @ B_APP for k in range(299)]]
    return lambda u: gain * lfilter(h, [1.0], u)


@pytest.mark.parametrize("plant", ["app-a", "continuous"])
def test_nmp_models_ililc_converges_and_stable_inversion_is_exact(plant):
    if plant == "app-a":
        system, r = DiscreteLTI.from_state_space(A_APP, B_APP, C_APP, 0.0, 1.0), bump(300, amplitude=1.0)
        truth_of = app_a_truth
    else:
        # ZOH zero e^{0.1} = 1.105: the non-causal pre-actuation decays as 1.105^-k, so a 300-sample lead
        system, r = DiscreteLTI.from_transfer_function(*NMP, 0.01, domain="continuous"), bump(1000, 0.5, lead=0.3)
        truth_of = lambda gain=1.1: zoh_truth(NMP, 0.01, gain)  # noqa: E731
    assert np.max(np.abs(system.zeros())) > 1.0  # non-minimum phase
    errors = run(build_law(system, r, "ililc"), truth_of(), 20)
    assert errors[-1] <= 1e-3 * errors[0]
    exact = run(build_law(system, r, "stable-inversion"), truth_of(1.0), 2)
    assert np.all(exact < 1e-6)


def test_biproper_model_inverts_through_its_feedthrough():
    num, den = [1.0, -1.3, -0.54], [1.0, -0.5, 0.06]  # D = 1, zeros 1.6 (NMP) and -0.3, poles 0.2, 0.3
    system = DiscreteLTI.from_transfer_function(num, den, 1.0)
    assert system.relative_degree == 0 and system.D == 1.0
    n = 400
    r = bump(n, amplitude=1.0)  # 60 samples at rest before the move: 1.6^-60 = 5e-13 of pre-actuation cut off
    inverse = LtiStableInverse(system.A, system.B, system.C, n, D=system.D)
    assert inverse.relative_degree == 0
    u = inverse.value(r)
    np.testing.assert_allclose(lfilter(num, den, u), r, rtol=0, atol=1e-12)  # exact, bounded non-causal input
    assert np.max(np.abs(u)) < 10
    rng = np.random.default_rng(2)
    y, v, w = (rng.standard_normal(n) for _ in range(3))
    J = inverse.jacobian(y)
    assert np.linalg.norm(inverse.jvp(y, v) - J @ v) <= 1e-10 * np.linalg.norm(J @ v)
    assert np.linalg.norm(inverse.vjp(y, w) - J.T @ w) <= 1e-10 * np.linalg.norm(J.T @ w)
    errors = run(IlilcLaw(r, inverse), lambda u: 1.1 * lfilter(num, den, u), 12)
    assert errors[-1] <= 1e-9 * errors[0]


def test_toeplitz_map_products_equal_the_dense_lifted_matrix():
    system = DiscreteLTI.from_transfer_function(*AXIS, T, domain="continuous", delay=2)
    n = 64
    model = ToeplitzLiftedMap(system.lifted(n))
    assert model.relative_degree == 3 and model.size == n - 3
    num, den, _ = cont2discrete(AXIS, T, "zoh")
    h = lfilter(num.ravel(), den, np.eye(n)[0])  # ZOH plant (scipy), impulse response h(0..)
    J = dense_toeplitz(h[1:], model.size)  # with the 2 delay samples: p(i) = h_delayed(i + 3) = h(i + 1)
    np.testing.assert_allclose(model.jacobian(np.zeros(model.size)), J, rtol=0, atol=1e-10 * np.max(np.abs(J)))
    J = model.jacobian(np.zeros(model.size))  # the map's own parameters, for the products
    rng = np.random.default_rng(4)
    x, v, w = (rng.standard_normal(model.size) for _ in range(3))
    for got, want in ((model.value(x), J @ x), (model.jvp(x, v), J @ v), (model.vjp(x, w), J.T @ w)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.max(np.abs(want)))


def test_ptype_default_is_the_recommended_monotone_gain_without_q():
    lag = DiscreteLTI.from_transfer_function([0.1], [1.0, -0.9], 0.01)  # Re P > 0 at every frequency
    law = build_law(lag, bump(500), "ptype")
    assert law.kp == pytest.approx(ptype_monotone(lag, 500)["gamma_recommended"], rel=1e-12)
    assert law.q is None and "whole band" in law.message
    assert build_law(lag, bump(500), "ptype", {"gain": 2.5, "q_hz": 3.0}).kp == 2.5


@pytest.mark.parametrize("law", ["ptype", "pd"])
def test_designed_q_makes_the_lifted_iteration_a_contraction(axis, law):
    """Where no gain is monotone on the whole band, the Q chosen keeps ||Q (I - g L P)||_2 < 1 (dense
    lifted matrices) for plant gain errors g from 0.5 to 1.5: the input converges monotonically."""
    n = 300
    learner = build_law(axis, np.zeros(n), law)
    assert learner.q is not None and "not monotone on the whole band" in learner.message
    P, Q, L = learner.model.matrix(), learner.q.matrix(), dense_toeplitz(learner.learning_column, n)
    for g in (0.5, 1.0, 1.5):
        assert np.linalg.norm(Q @ (np.eye(n) - g * L @ P), 2) < 1.0


def test_constrained_keeps_the_files_limits(axis):
    r = bump(N)
    learner = build_law(axis, r, "constrained", input_limits=(-1e-4, 9e-4), rate_limit=8e-6)
    u = learner.initial_input()
    truth = zoh_truth(AXIS, T)
    for _ in range(4):
        u = learner.update(u, truth(u))
        assert u.min() >= -1e-4 and u.max() <= 9e-4 and np.max(np.abs(np.diff(u))) <= 8e-6


@pytest.mark.parametrize("law", [law for law in LAW_OPTIONS if law != "none"])
def test_state_round_trip(axis, law):
    r = bump(400)
    truth = zoh_truth(AXIS, T)
    learner = build_law(axis, r, law)
    u = learner.update(learner.initial_input(), truth(learner.initial_input()))
    fresh = build_law(axis, r, law)
    fresh.set_state(learner.get_state())
    np.testing.assert_allclose(fresh.update(u, truth(u)), learner.update(u, truth(u)), rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("law,options,match", [
    ("ptype", {"gamma": 1.0}, r"'gamma'.*known options: gain, q_hz"),
    ("pd", {"kp": "fast"}, r"'kp' must be a finite number, got 'fast'"),
    ("norm-optimal", {"weight_change": True}, r"'weight_change' must be a finite number"),
    ("gradient", {"gamma": math.nan}, r"'gamma' must be a finite number"),
    ("adaptive-q", {"dwell": 2.5}, r"'dwell' must be an integer"),
    ("adaptive-q", {"certificate": "proof"}, r"'certificate' must be one of"),
    ("adaptive-q", {"omega0": 30.0, "omega0_hz": 5.0}, r"omega0 \[rad/s\] or omega0_hz"),
    ("ililc", {"gain": 1.0}, r"'gain'.*known options: none"),
    ("newton", {}, r"unknown law 'newton'"),
])
def test_bad_options_name_the_key(axis, law, options, match):
    with pytest.raises(LawError, match=match):
        build_law(axis, bump(200), law, options)


def test_option_values_are_parsed_by_kind():
    assert parse_options("adaptive-q", {"dwell": 10.0, "width": None, "kp": "0.5"}) == {"dwell": 10, "width": None,
                                                                                        "kp": 0.5}


def test_models_a_law_does_not_apply_to_are_refused_naming_poles_or_zeros():
    r = bump(300)
    unstable = DiscreteLTI.from_transfer_function([1.0], [1.0, -1.05], 0.01)
    for law in ("norm-optimal", "constrained", "gradient", "adaptive-q"):
        with pytest.raises(LawError, match=r"poles .*1\.05"):
            build_law(unstable, r, law)
    on_circle = DiscreteLTI.from_transfer_function([1.0, 1.0], [1.0, -1.2, 0.5], 0.01)  # zero at z = -1
    for law in ("ililc", "stable-inversion"):
        with pytest.raises(LawError, match=r"zeros on it: -1"):
            build_law(on_circle, r, law)

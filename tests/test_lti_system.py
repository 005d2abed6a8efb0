"""DiscreteLTI, zoh and the model checks against independent computations (scipy.signal, dense matrices)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.signal import cont2discrete, dimpulse, dlsim, freqz

from ilc_core.lti import DiscreteLTI, ModelError, applicable_laws, bode, check_law, model_report, ptype_monotone, zoh

T = 0.0025


def scipy_impulse(system_tuple, n):
    """h(0..n-1) of a discrete (num, den) or (A, B, C, D) system by scipy.signal.dimpulse.

    dt = 1: h does not depend on it, and dimpulse's time axis can lose a sample for fractional dt.
    """
    return np.squeeze(dimpulse((*system_tuple, 1.0), n=n)[1][0])


def third_order():
    """Position loop of a DC motor + load: G = K / (s (tau s + 1)(s / wb + 1)) under unity feedback."""
    K, tau, wb = 60.0, 0.02, 400.0
    den = np.polymul(np.polymul([1.0, 0.0], [tau, 1.0]), [1.0 / wb, 1.0])
    return [K], np.polyadd(den, [K])


# --- zoh ---------------------------------------------------------------------------------------
def test_zoh_matches_cont2discrete():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4)) - 3.0 * np.eye(4)
    B = rng.normal(size=(4, 2))
    Ad, Bd = zoh(A, B, 0.01)
    Ad_ref, Bd_ref, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), 0.01, method="zoh")
    np.testing.assert_allclose(Ad, Ad_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("A, B, T_", [(np.eye(2), np.ones(3), 0.1), (np.ones((2, 3)), np.ones(2), 0.1),
                                      (np.eye(2), np.ones(2), 0.0), (np.eye(2), np.ones(2), float("nan"))])
def test_zoh_refuses_bad_input(A, B, T_):
    with pytest.raises(ValueError, match="zoh"):
        zoh(A, B, T_)


# --- construction and responses -----------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:Badly conditioned filter coefficients")  # cont2discrete's ~1e-17 leading num
def test_continuous_transfer_function_is_zoh_discretised():
    num, den = third_order()
    plant = DiscreteLTI.from_transfer_function(num, den, T, domain="continuous")
    numd, dend, _ = cont2discrete((num, den), T, method="zoh")
    h_ref = scipy_impulse((np.squeeze(numd), dend), 400)
    np.testing.assert_allclose(plant.impulse_response(400), h_ref, rtol=0, atol=1e-12 * np.max(np.abs(h_ref)))
    assert plant.order == 3 and plant.relative_degree == 1 and plant.is_stable


def test_discrete_models_impulse_response_matches_dimpulse():
    num, den = [0.5, 0.2], [1.0, -1.2, 0.5, -0.1]
    plant = DiscreteLTI.from_transfer_function(num, den, T)
    np.testing.assert_allclose(plant.impulse_response(60), scipy_impulse((num, den), 60), atol=1e-13)
    A = [[0.5, 0.1], [-0.2, 0.8]]
    B, C, D = [[1.0], [0.5]], [[0.3, -1.0]], 0.25
    ss = DiscreteLTI.from_state_space(A, B, C, D, T)
    np.testing.assert_allclose(ss.impulse_response(40), scipy_impulse((np.array(A), np.array(B), np.array(C),
                                                                        np.array([[D]])), 40), atol=1e-13)
    assert ss.relative_degree == 0


def test_simulate_matches_dlsim_with_initial_state():
    A, B, C = np.array([[0.9, 0.2], [0.0, 0.7]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    plant = DiscreteLTI.from_state_space(A, B.ravel(), C.ravel(), 0.0, T)
    u, x0 = np.random.default_rng(1).normal(size=200), np.array([0.3, -0.1])
    _, y_ref, _ = dlsim((A, B, C, np.zeros((1, 1)), T), u, x0=x0)
    np.testing.assert_allclose(plant.simulate(u, x0), y_ref[:, 0], atol=1e-12)
    np.testing.assert_allclose(plant.simulate(u), plant.lifted(200).simulate(u), atol=1e-12)


def test_sampling_zeros_of_a_triple_integrator():
    # ZOH of 1/s^3: T^3/6 (z^2 + 4z + 1)/(z - 1)^3, zeros -2 +- sqrt(3) (Astrom, Hagander & Sternby 1984)
    plant = DiscreteLTI.from_transfer_function([1.0], [1.0, 0.0, 0.0, 0.0], 0.1, domain="continuous")
    np.testing.assert_allclose(np.sort(plant.zeros().real), [-2 - np.sqrt(3), -2 + np.sqrt(3)], atol=1e-9)
    np.testing.assert_allclose(plant.poles(), np.ones(3), atol=1e-4)  # triple root: sensitive at eps^(1/3)
    assert not plant.is_stable and plant.dc_gain == np.inf


def test_poles_and_zeros_of_a_known_discrete_system():
    # P(z) = (z - 0.5)(z + 2) / ((z - 0.9)(z^2 - z + 0.5))
    num, den = np.poly([0.5, -2.0]), np.polymul([1.0, -0.9], [1.0, -1.0, 0.5])
    plant = DiscreteLTI.from_transfer_function(num, den, T)
    np.testing.assert_allclose(plant.zeros(), [-2.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(plant.poles()), np.sort_complex(np.roots(den)), atol=1e-12)
    assert plant.relative_degree == 1 and plant.is_stable


def test_delay_shifts_the_impulse_response_and_keeps_the_zeros():
    num, den = third_order()
    base = DiscreteLTI.from_transfer_function(num, den, T, domain="continuous")
    late = DiscreteLTI.from_transfer_function(num, den, T, domain="continuous", delay=4)
    h, h4 = base.impulse_response(100), late.impulse_response(104)
    np.testing.assert_array_equal(h4[:4], 0.0)
    np.testing.assert_allclose(h4[4:], h, atol=1e-15)
    assert late.relative_degree == base.relative_degree + 4 and late.order == base.order + 4
    np.testing.assert_allclose(late.zeros(), base.zeros(), atol=1e-8)
    assert np.sum(np.abs(late.poles()) < 1e-12) == 4


def test_static_gain_with_delay():
    plant = DiscreteLTI.from_transfer_function([3.0], [2.0], T, delay=2)
    np.testing.assert_array_equal(plant.impulse_response(5), [0.0, 0.0, 1.5, 0.0, 0.0])
    assert plant.relative_degree == 2 and plant.dc_gain == pytest.approx(1.5) and plant.zeros().size == 0


def test_dc_gain_of_known_transfer_functions():
    assert DiscreteLTI.from_transfer_function([77.0], [1.0, 8.8], T, "continuous").dc_gain == pytest.approx(8.75)
    # (z + 0.5) / (z^2 - 1.2 z + 0.5): P(1) = 1.5 / 0.3
    assert DiscreteLTI.from_transfer_function([1.0, 0.5], [1.0, -1.2, 0.5], T).dc_gain == pytest.approx(5.0)


def test_frequency_response_matches_freqz():
    num, den = [0.5, 0.2], [1.0, -1.2, 0.5, -0.1]
    plant = DiscreteLTI.from_transfer_function(num, den, T)
    theta = np.linspace(0.0, np.pi, 257)
    _, ref = freqz([0.0, 0.0, *num], den, worN=theta)  # freqz is in powers of z^-1: P = z^-2 (0.5 + 0.2 z^-1) / ...
    np.testing.assert_allclose(plant.frequency_response(theta), ref, rtol=1e-12, atol=1e-12)
    magnitude, phase = bode(plant, theta / (2 * np.pi * T))
    np.testing.assert_allclose(magnitude, np.abs(ref), rtol=1e-12)
    np.testing.assert_allclose(np.exp(1j * np.radians(phase)), ref / np.abs(ref), atol=1e-12)
    with pytest.raises(ModelError, match="freqs_hz.*Nyquist"):
        bode(plant, [1.0 / T])


def test_aligned_state_space_reproduces_the_aligned_markov_parameters():
    num, den = [1.0, 0.3], [1.0, -0.5, 0.2, 0.1, 0.0]  # relative degree 3
    lifted = DiscreteLTI.from_transfer_function(num, den, T).lifted(30)
    ss = lifted.state_space
    p = [ss.D] + [(ss.C @ np.linalg.matrix_power(ss.A, k) @ ss.B)[0, 0] for k in range(29)]
    assert lifted.relative_degree == 3
    np.testing.assert_allclose(p, lifted.markov, atol=1e-14)


# --- impulse-response models -------------------------------------------------------------------
def test_impulse_response_model_keeps_h_and_finds_the_era_order():
    num, den = third_order()
    truth = DiscreteLTI.from_transfer_function(num, den, T, domain="continuous")
    h = truth.impulse_response(800)
    plant = DiscreteLTI.from_impulse_response(h, T, delay=2)
    assert plant.order == 3 + 2 and plant.realisation_fit < 1e-6 and plant.relative_degree == 3
    np.testing.assert_array_equal(plant.lifted(300).impulse_response, np.concatenate([[0, 0], h])[:303])
    np.testing.assert_allclose(plant.zeros(), truth.zeros(), rtol=1e-5)
    u = np.random.default_rng(0).normal(size=100)
    np.testing.assert_allclose(plant.simulate(u), np.convolve(np.concatenate([[0, 0], h]), u)[:100], atol=1e-12)
    with pytest.raises(ModelError, match="x0"):
        plant.simulate(u, np.zeros(5))


def test_fir_impulse_response_is_realised_exactly():
    plant = DiscreteLTI.from_impulse_response([0.0, 1.0, 0.5, 0.25], T)
    assert plant.order == 3 and plant.realisation_fit < 1e-12
    ss = plant.aligned_state_space()
    np.testing.assert_allclose([ss.D, (ss.C @ ss.B)[0, 0], (ss.C @ ss.A @ ss.B)[0, 0]], [1.0, 0.5, 0.25], atol=1e-12)
    np.testing.assert_allclose(plant.frequency_response([0.0]), [1.75])


def test_noise_impulse_response_needs_an_explicit_order():
    noise = np.random.default_rng(0).normal(size=500)
    with pytest.raises(ModelError, match="order: no ERA realisation of order <= 40"):
        DiscreteLTI.from_impulse_response(noise, T)
    plant = DiscreteLTI.from_impulse_response(noise, T, order=4)
    assert plant.order == 4 and plant.realisation_fit > 1e-3


# --- validation ----------------------------------------------------------------------------------
@pytest.mark.parametrize("build, key, text", [
    (lambda: DiscreteLTI.from_transfer_function([1, 2, 3], [1, 2], T), "num", "improper"),
    (lambda: DiscreteLTI.from_transfer_function([1], [0, 1, 2], T), "den", "leading coefficient"),
    (lambda: DiscreteLTI.from_transfer_function([1], [1, float("inf")], T), "den", "finite"),
    (lambda: DiscreteLTI.from_transfer_function([float("nan")], [1, 1], T), "num", "finite"),
    (lambda: DiscreteLTI.from_transfer_function([0.0], [1, 1], T), "num", "does not depend|would not depend"),
    (lambda: DiscreteLTI.from_transfer_function(["a"], [1, 1], T), "num", "numbers"),
    (lambda: DiscreteLTI.from_transfer_function([1], [1, 1], -1.0), "sample_time", "> 0"),
    (lambda: DiscreteLTI.from_transfer_function([1], [1, 1], T, delay=1.5), "delay", "non-negative integer"),
    (lambda: DiscreteLTI.from_transfer_function([1], [1, 1], T, domain="laplace"), "domain", "continuous"),
    (lambda: DiscreteLTI.from_state_space([[1, 2]], [1], [1], 0, T), "A", "square"),
    (lambda: DiscreteLTI.from_state_space(np.eye(2), [1, 0, 0], [1, 0], 0, T), "B", r"\(2, 1\)"),
    (lambda: DiscreteLTI.from_state_space(np.eye(2), [1, 0], [[1], [0]], 0, T), "C", r"\(1, 2\)"),
    (lambda: DiscreteLTI.from_state_space(np.eye(2), [1, 0], [1, 0], [1, 2], T), "D", "one finite number"),
    (lambda: DiscreteLTI.from_state_space(np.eye(2), [1, 0], [0, 1], 0, T), "model", "does not depend"),
    (lambda: DiscreteLTI.from_impulse_response([0.0, 0.0], T), "h", "zero"),
    (lambda: DiscreteLTI.from_impulse_response([[1.0]], T), "h", "1-D"),
    (lambda: DiscreteLTI.from_impulse_response([0.0, 1.0, 0.5], T, order=0), "order", "positive integer"),
    (lambda: DiscreteLTI.from_transfer_function([1], [1, -0.5], T).lifted(1), "n_samples", "relative degree 1"),
])
def test_bad_models_raise_model_error_naming_the_key(build, key, text):
    with pytest.raises(ModelError, match=text) as info:
        build()
    assert info.value.key == key and str(info.value).startswith(f"{key}: ")


# --- analysis ------------------------------------------------------------------------------------
def brute_force_gamma_max(p, theta, gammas):
    """Largest gamma of ``gammas`` with max |1 - gamma P(e^{j theta})| < 1, P by freqz of the aligned p."""
    _, P = freqz(p, [1.0], worN=theta)
    ok = [g for g in gammas if np.max(np.abs(1.0 - g * P)) < 1.0]
    return max(ok) if ok else None


@pytest.mark.filterwarnings("ignore:Badly conditioned filter coefficients")
def test_ptype_gamma_max_against_brute_force_and_lifted_norm():
    num, den = [77.0], [1.0, 8.8]  # a first-order velocity loop [m/s per V] behind one sample of delay
    plant = DiscreteLTI.from_transfer_function(num, den, T, domain="continuous", delay=1)
    result = ptype_monotone(plant, 400)
    assert result["monotone_possible"] and result["relative_degree"] == 2
    numd, dend, _ = cont2discrete((num, den), T, method="zoh")
    p = scipy_impulse((np.squeeze(numd), dend), 401)[1:]  # delayed h(k) = h_0(k - 1); aligned p(i) = h(i + 2)
    gammas = np.linspace(0.0, 2.0 * result["gamma_max"], 2001)[1:]
    brute = brute_force_gamma_max(p, np.linspace(0.0, np.pi, 20001), gammas)
    assert brute == pytest.approx(result["gamma_max"], rel=2e-3)
    P = toeplitz(p[:60], np.zeros(60))  # dense lifted plant for N = 60
    assert np.linalg.norm(np.eye(60) - result["gamma_recommended"] * P, 2) < 1.0
    assert np.linalg.norm(np.eye(60) - 0.999 * result["gamma_max"] * P, 2) < 1.0 + 1e-9


def test_ptype_reports_where_monotonicity_fails():
    # lightly damped resonance at 1 Hz: the aligned phase passes -90 deg, Re P < 0 above it
    plant = DiscreteLTI.from_transfer_function([(2 * np.pi) ** 2], [1.0, 0.4 * np.pi, (2 * np.pi) ** 2], 0.01,
                                               domain="continuous")
    result = ptype_monotone(plant, 2000)
    assert not result["monotone_possible"] and result["gamma_max"] is None
    lo, hi = result["failing_band_hz"]
    assert 0.5 < lo < 1.2 and hi <= 50.0 and "Hz" in result["message"]
    theta = 2 * np.pi * np.array([lo, hi]) * 0.01
    assert np.all((plant.frequency_response(theta) * np.exp(1j * theta)).real <= 1e-3)


def test_model_report_flags_non_minimum_phase_zeros():
    # (-s + 2) / ((s + 1)(s + 3)): a right-half-plane zero maps outside the unit circle under ZOH
    plant = DiscreteLTI.from_transfer_function([-1.0, 2.0], [1.0, 4.0, 3.0], 0.05, domain="continuous")
    report = model_report(plant)
    assert report["stable"] and not report["minimum_phase"] and report["relative_degree"] == 1
    (zero,) = report["zeros"]
    assert zero["non_minimum_phase"] and zero["abs"] > 1.0
    assert report["dc_gain"] == pytest.approx(2.0 / 3.0)
    freqs = sorted(p["frequency_hz"] for p in report["poles"])
    np.testing.assert_allclose(freqs, [1 / (2 * np.pi), 3 / (2 * np.pi)], rtol=1e-9)


def test_applicable_laws_give_a_reason_for_each_refusal():
    integrator = DiscreteLTI.from_transfer_function([1.0], [1.0, -1.0], T)
    fit = applicable_laws(integrator, 100)
    assert "adaptive-q" not in fit.applicable and "1" in fit.reasons["adaptive-q"]
    assert "norm-optimal" in fit.applicable
    unstable = DiscreteLTI.from_transfer_function([1.0], [1.0, -1.05], T)
    fit = applicable_laws(unstable)
    assert set(fit.reasons) == {"norm-optimal", "constrained", "gradient", "adaptive-q"}
    assert all("1.05" in reason for reason in fit.reasons.values())
    with pytest.raises(ModelError, match="law: gradient does not apply.*1.05"):
        check_law(unstable, "gradient")
    feedthrough = DiscreteLTI.from_transfer_function([1.0, 0.0], [1.0, -0.5], T)
    assert applicable_laws(feedthrough).reasons == {}  # the stable inverse handles D != 0 (relative degree 0)
    from ilc_core.description.laws import build_law

    r = np.sin(np.linspace(0, 3, 50))
    u = build_law(feedthrough, r, "stable-inversion").initial_input()
    np.testing.assert_allclose(feedthrough.simulate(u), r, atol=1e-12)
    circle_zero = DiscreteLTI.from_transfer_function([1.0, 1.0], [1.0, -0.5, 0.0], T)  # zero at z = -1
    assert "zeros on it: -1" in applicable_laws(circle_zero).reasons["ililc"]
    short = applicable_laws(DiscreteLTI.from_transfer_function([1.0], [1.0, 0.0, 0.0], T), 2)
    assert short.applicable == () and "relative degree 2" in short.reasons["none"]

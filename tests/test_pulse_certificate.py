"""Certificates of pulse design: quadratic stability of the vertex polytope (quadratic.py, the condition of
Theorem 1) and the fixed-filter analysis LMI that certifies a returned waveform (analysis.py).

Numbers: issue 12 and the corrected extraction 1.4 (the four printed mode-1 vertex matrices have common
contraction rate 1.000885 with a dual certificate of margin 1.4e-5; half-size vertices 0.9928). Everything
else is checked against independent computations: closed-form rates, a separate cvxpy formulation, exact
Gramians and long simulations.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov
from scipy.signal import lfilter

from ilc_core.pulse.analysis import (
    LMI_MARGIN,
    CertificateError,
    cascade_systems,
    certify_waveform,
    robust_h2,
    tail_filter,
)
from ilc_core.pulse.ipm import TOL_GAP
from ilc_core.pulse.quadratic import quadratic_stability, varying_part
from ilc_core.pulse.waveform import truncate
from sim_plants.inkjet import channel


def mode1_matrices(scale: float = 1.0) -> np.ndarray:
    """[[0, -a2], [1, -a1]] of mode 1 at the printed vertices times ``scale`` (eq. 4, states x1, x2)."""
    out = []
    for d in channel.vertices() * scale:
        a1, a2 = channel.mode1(d)
        out.append([[0.0, -a2], [1.0, -a1]])
    return np.array(out)


def common_p_exists(A: np.ndarray, rho: float) -> bool:
    """Independent formulation: P >= I with A_i^T P A_i <= rho^2 P (cvxpy, Clarabel)."""
    n = A.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    problem = cp.Problem(cp.Minimize(cp.trace(P)), [P >> np.eye(n)] + [rho ** 2 * P - Ai.T @ P @ Ai >> 0 for Ai in A])
    problem.solve(solver="CLARABEL")
    return problem.status == "optimal"


# ---- quadratic stability --------------------------------------------------------------------------------------

def test_printed_polytope_is_not_quadratically_stable():
    """Issue 12: rate 1.000885 > 1 (bisection) and a dual certificate with margin 1.4e-5 (Y_i >= 0, sum tr Y_i = 1);
    the independent formulation finds P just above the rate and none just below."""
    A = mode1_matrices()
    qs = quadratic_stability(A)
    assert not qs.stable
    assert qs.rate == pytest.approx(1.000885, abs=1e-6)
    assert qs.dual_margin == pytest.approx(1.4e-5, rel=0.05) and qs.dual_dimension == 2
    assert common_p_exists(A, qs.rate * (1 + 2e-5)) and not common_p_exists(A, qs.rate * (1 - 2e-5))
    assert "common contraction rate 1.00089 > 1)" in qs.describe()


def test_half_size_polytope_is_quadratically_stable():
    """Issue 12: with the vertices Delta_i / 2 the rate is 0.9928 < 1; again bracketed by the independent check."""
    A = mode1_matrices(0.5)
    qs = quadratic_stability(A)
    assert qs.stable and qs.rate == pytest.approx(0.9928, abs=5e-5)
    assert common_p_exists(A, qs.rate * (1 + 2e-5)) and not common_p_exists(A, qs.rate * (1 - 2e-5))
    assert np.isnan(qs.dual_margin)


def test_rate_of_the_service_realisation_equals_mode1_rate():
    """The service's design coordinates (observer canonical, 4 states, balanced) have the same rate as the mode-1
    matrices, and the shared second mode is split off: the dual certificate lives on a 2-state block."""
    from ilc_core.pulse.design import reference_for
    from ilc_core.pulse.model import build_model
    from ilc_core.pulse.request import PulseRequest

    for scale in (1.0, 0.5):
        vnum, vden = channel.vertex_models(channel.vertices() * scale)
        req = PulseRequest(method="robust-common", plant_preset="khalate2012", reference_order=2,
                           vertex_numerators=vnum.tolist(), vertex_denominators=vden.tolist()).validate()
        model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators,
                            reference_for(req))
        assert varying_part(model.A_S).shape == (4, 2, 2)
        ours, reference = quadratic_stability(model.A_S), quadratic_stability(mode1_matrices(scale))
        assert ours.rate == pytest.approx(reference.rate, abs=1e-6) and ours.stable == reference.stable
        assert scale == 0.5 or ours.dual_margin > 0


def test_closed_form_rates():
    """One matrix: the rate is its spectral radius. Scaled rotations r_i R(theta_i) (normal and commuting,
    P = I): the largest r_i. A pair whose midpoint has spectral radius 2: rate >= 2 (the LMI is convex in A).
    The non-normal J needs an ill-conditioned P, so the feasibility threshold T_FEASIBLE costs ~1e-6 there."""
    J = np.array([[0.9, 5.0], [0.0, 0.8]])
    qs = quadratic_stability(J[None])
    assert qs.stable and qs.rate == pytest.approx(0.9, abs=1e-5) and qs.rate >= 0.9

    def rot(r, t):
        return r * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])

    qs = quadratic_stability(np.array([rot(0.95, 0.3), rot(0.7, 1.1), rot(0.99, -0.4)]))
    assert qs.stable and qs.rate == pytest.approx(0.99, abs=1e-6)
    A1 = np.array([[0.5, 3.0], [0.0, 0.5]])
    qs = quadratic_stability(np.array([A1, A1.T]))
    assert not qs.stable and qs.rate >= 2.0 - 1e-6 and qs.dual_margin > 0


# ---- the analysis LMI -----------------------------------------------------------------------------------------

def _system(seed: int, n: int = 3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal(n), rng.standard_normal(n)


def test_analysis_of_one_system_is_its_h2_norm():
    """One vertex: the certified bound is the Gramian value from above, within the solver's gap (ipm.TOL_GAP);
    at a rate rho < 1 it is the weighted sum_k rho^(-2(k-1)) e(k)^2, checked by simulation."""
    A, B, C = _system(1)
    exact = float(C @ solve_discrete_lyapunov(A, np.outer(B, B)) @ C)
    bound = robust_h2(A[None], B[None], C)
    assert exact <= bound.value <= exact * (1 + TOL_GAP) and bound.margin > LMI_MARGIN
    rho = 0.95
    e = C @ np.array([np.linalg.matrix_power(A, k) @ B for k in range(600)]).T  # e(k+1), k = 0..599
    weighted = robust_h2(A[None], B[None], C, rate=rho)
    assert weighted.value == pytest.approx(np.sum(e ** 2 * rho ** (-2.0 * np.arange(600))), rel=TOL_GAP)
    with pytest.raises(CertificateError, match="not stable at rate"):
        robust_h2(A[None], B[None], C, rate=0.5)
    assert robust_h2(A[None], 0 * B[None], C).value == 0.0  # no input (a tail that underflowed): e = 0


def test_analysis_bound_covers_the_polytope():
    """Two vertices: the bound is at least the exact cost of every convex combination (sampled densely), and at
    most the common-Lyapunov (quadratic) bound, which is one feasible point of the same LMI."""
    A0, B0, C = _system(2)
    A1, B1 = A0 + 0.05 * np.random.default_rng(5).standard_normal((3, 3)), B0 * 1.3
    assert np.max(np.abs(np.linalg.eigvals(A1))) < 1.0
    bound = robust_h2(np.array([A0, A1]), np.array([B0, B1]), C).value
    exact = [C @ solve_discrete_lyapunov((1 - t) * A0 + t * A1, np.outer((1 - t) * B0 + t * B1,
                                                                         (1 - t) * B0 + t * B1)) @ C
             for t in np.linspace(0, 1, 201)]
    assert max(exact) <= bound
    P = cp.Variable((3, 3), symmetric=True)
    cons = [cp.bmat([[P, Ai @ P, Bi.reshape(-1, 1)], [P @ Ai.T, P, np.zeros((3, 1))],
                     [Bi.reshape(1, -1), np.zeros((1, 3)), np.eye(1)]]) >> 0 for Ai, Bi in ((A0, B0), (A1, B1))]
    common = cp.Problem(cp.Minimize(C @ P @ C), cons)
    common.solve(solver="CLARABEL")
    assert bound <= common.value * (1 + TOL_GAP)


def test_truncated_waveform_certificate_covers_every_model():
    """certify_waveform on a filter and a two-vertex plant family: the certified bound exceeds the exact cost of the
    cut waveform (long simulation) at every sampled model; tau and sigma exceed their exact values; on one model the
    tail terms are exact (equal to simulation)."""
    A_F, B_F, C_F = np.array([[0.97, 0.1], [-0.1, 0.96]]), np.array([1.0, 0.3]), np.array([0.8, -0.4])
    F = (A_F, B_F, C_F, 0.5)
    A_S = np.array([[[1.5, 1.0], [-0.7, 0.0]], [[1.6, 1.0], [-0.75, 0.0]]])  # observer canonical, poles ~0.85
    B_S = np.array([[1.0, 0.4], [0.9, 0.5]])
    C_S = np.array([1.0, 0.0])
    y = lfilter([0.0, 1.0, -0.3], [1.0, -1.2, 0.5], np.r_[1.0, np.zeros(399)])
    from ilc_core.pulse.era import era, pulse_response

    r = era(y, 2)
    ref = (r.A, r.B, r.C)
    K, N = 60, 6000
    cert = certify_waveform(F, A_S, B_S, C_S, ref, K)
    u = truncate(*F, K).samples
    u_full = truncate(*F, N).samples
    y_ref = pulse_response(*ref, N)
    for t in np.linspace(0.0, 1.0, 11):
        A, B = (1 - t) * A_S[0] + t * A_S[1], (1 - t) * B_S[0] + t * B_S[1]
        den = np.r_[1.0, -A[:, 0]]
        num = np.r_[0.0, B]
        cut = lfilter(num, den, np.r_[u, np.zeros(N - K)]) - y_ref
        full = lfilter(num, den, u_full) - y_ref
        tail = lfilter(num, den, np.r_[np.zeros(K), u_full[K:]])
        assert np.sum(cut ** 2) <= cert.bound
        assert np.sum(full ** 2) <= cert.filter_bound
        assert np.sqrt(np.sum(tail ** 2)) <= cert.tail_input
        assert np.sqrt(np.sum(full[K:] ** 2)) <= cert.tail_error
    assert cert.bound == pytest.approx(cert.filter_bound + 2 * cert.tail_error * cert.tail_input + cert.tail_input ** 2)
    one = certify_waveform(F, A_S[:1], B_S[:1], C_S, ref, K)
    den, num = np.r_[1.0, -A_S[0][:, 0]], np.r_[0.0, B_S[0]]
    full = lfilter(num, den, u_full) - y_ref
    assert one.exact_tail and one.tail_error == pytest.approx(np.sqrt(np.sum(full[K:] ** 2)), rel=1e-6)
    assert one.tail_input == pytest.approx(np.sqrt(np.sum(lfilter(num, den, np.r_[np.zeros(K), u_full[K:]]) ** 2)),
                                           rel=1e-6)


def test_tail_filter_continues_the_cut_response():
    """F delta - q^-K F_tail delta is the first K samples of F's response (u_K): the tail filter's response is
    u(K + j)."""
    A_F, B_F, C_F, D_F = np.array([[0.9, 0.3], [-0.2, 0.8]]), np.array([1.0, -0.5]), np.array([0.3, 1.2]), 0.7
    K = 25
    full = truncate(A_F, B_F, C_F, D_F, K + 40).samples
    np.testing.assert_allclose(truncate(*tail_filter((A_F, B_F, C_F, D_F), K), 40).samples, full[K:], rtol=1e-12)
    A, B, C = cascade_systems((A_F, B_F, C_F, D_F), np.array([[[0.5]]]), np.array([[2.0]]), np.array([1.0]))
    assert A.shape == (1, 3, 3) and C.tolist() == [0.0, 0.0, 1.0]


def test_theorem2_synthesis_point_certifies_its_filter():
    """(21) is the analysis LMI (27) of the recovered filter with the structured slack (lmi_pdlf.analysis_point):
    on the order-2 design its M_i pass the strict check in numpy, so robust_h2 returns it without an SDP, at the
    synthesis bound (max C P_i C', just below W) and within 1e-4 of a fresh analysis (which solves with
    eps = 1e-7 at a 2e-4 gap); the exact vertex costs of the filter lie below it. A start that violates the
    LMIs (P_i halved) is not used."""
    from ilc_core.pulse.analysis import error_systems
    from ilc_core.pulse.design import reference_for, synthesise
    from ilc_core.pulse.model import build_model
    from ilc_core.pulse.request import PulseRequest

    req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012", reference_order=2).validate()
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators,
                        reference_for(req))
    sol = synthesise("robust-pdlf", model)
    A, B, C = error_systems((sol.A, sol.B, sol.C, sol.D), model.A_S, model.B_S, model.C_S,
                            (model.A_R, model.B_R, model.C_R))
    start = sol.raw["analysis_point"]
    reused = robust_h2(A, B, C, start=start)
    assert reused.solver == "synthesis" and reused.margin > LMI_MARGIN
    assert reused.value <= sol.gamma and reused.value == pytest.approx(sol.gamma, rel=1e-6)  # max C P_i C' <= W
    fresh = robust_h2(A, B, C)
    assert fresh.solver != "synthesis" and reused.value == pytest.approx(fresh.value, rel=1e-4)
    exact = [C @ solve_discrete_lyapunov(Ai, np.outer(Bi, Bi)) @ C for Ai, Bi in zip(A, B)]
    assert max(exact) <= reused.value
    P, La, Lb, Lc, Ld = start
    broken = robust_h2(A, B, C, start=([Pi / 2 for Pi in P], La, Lb, Lc, Ld))
    assert broken.solver != "synthesis" and broken.value == pytest.approx(fresh.value, rel=1e-9)

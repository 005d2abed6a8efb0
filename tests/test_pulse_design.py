"""Pulse synthesis (Lemma 1, Theorem 1, corrected Theorem 2, FIR) and the certificates of the returned pulses.

The paper's y_ref (its ref. [7]) is not available, so none of its six cost values (0.1172, 189.53, 104.27,
143.68, 52.21, 70.82) can be reproduced: every design here tracks the documented surrogate reference
(extraction 4.2). What is compared with numbers: Lemma 1 against an independent long-FIR least-squares
optimum, the extraction's own surrogate-C trial numbers (gamma_nom 2.6286, F_opt grid worst case 77.27 at
Delta_1, max |u| 30.7 V; Theorem 2 with the eq. (4) realisation 69.47 / 48.61 / 28.26), and issue 12's
numbers (Theorem 1 infeasible on the printed polytope with rate 1.00089; the cut Lemma 1 waveform's nominal
cost 2.62901 above gamma_nom 2.62849). Theorem 1 is feasible exactly on quadratically stable polytopes, so
its invariants are checked on the half-size polytope (vertices Delta_i / 2). The robust designs use the
order-2 realisation of the surrogate (n = 6: seconds instead of minutes per SDP); the invariants hold for
any reference. The order-8 robust designs are timed in bench/bench_pulse.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve
from scipy.signal import lfilter

from ilc_core.pulse.analysis import LMI_MARGIN, tail_filter
from ilc_core.pulse.design import filter_generator, reference_for, run_design, synthesise
from ilc_core.pulse.era import pulse_response
from ilc_core.pulse.fir import quadratic_cost
from ilc_core.pulse.grid import polytope_grid
from ilc_core.pulse.h2 import generator_costs
from ilc_core.pulse.ipm import TOL_GAP
from ilc_core.pulse.lmi_pdlf import recover
from ilc_core.pulse.model import build_model, observer_canonical
from ilc_core.pulse.request import PulseRequest, design_pulse
from ilc_core.pulse.sdp import FilterSolution
from ilc_core.pulse.waveform import truncate
from sim_plants.inkjet import channel

SMALL = 2    # reference order for the robust designs
THEOREM1_INFEASIBLE = ("Theorem 1 infeasible: the vertex polytope is not quadratically stable "
                       "(common contraction rate 1.00089 > 1)")


def _design(method: str, order: int = 0, **fields) -> dict:
    return run_design(PulseRequest(method=method, plant_preset="khalate2012", reference_order=order,
                                   **fields).validate())


def _half() -> dict:
    vnum, vden = channel.vertex_models(0.5 * channel.vertices())
    return {"vertex_numerators": vnum.tolist(), "vertex_denominators": vden.tolist()}


@pytest.fixture(scope="module")
def small():
    """Lemma 1 and Theorem 2 on the order-2 surrogate reference, printed polytope."""
    return {m: _design(m, SMALL) for m in ("nominal", "robust-pdlf")}


@pytest.fixture(scope="module")
def half():
    """Lemma 1, Theorem 1 and Theorem 2 on the order-2 surrogate reference, half-size polytope."""
    return {m: _design(m, SMALL, **_half()) for m in ("nominal", "robust-common", "robust-pdlf")}


@pytest.fixture(scope="module")
def nominal8():
    return _design("nominal")


def test_lemma1_equals_long_fir_least_squares(nominal8):
    """Invariant 1: gamma_nom (Lemma 1) = nominal cost of F_opt = min_u ||y_ref - h * u||^2 (N = 2000) within 0.5 %;
    the certified nominal_bound of the returned 800 samples is within 0.1 % of gamma_nom."""
    req = PulseRequest(method="nominal", plant_preset="khalate2012").validate()
    ref = reference_for(req)
    A, B, C = observer_canonical(req.numerator, req.denominator)
    R, c = quadratic_cost(A[0], B[0], C, ref.A, ref.B, ref.C, 2000)
    beta = solve(R, c, assume_a="pos")
    fir_ls = ref.norm_sq - c @ beta
    cert = nominal8["certificate"]
    assert cert["synthesis_bound"] == pytest.approx(fir_ls, rel=5e-3)
    assert nominal8["nominal_cost"] == pytest.approx(fir_ls, rel=5e-3)
    assert nominal8["gamma_upper"] is None and nominal8["nominal_bound"] == cert["bound"]
    assert nominal8["nominal_cost"] <= nominal8["nominal_bound"] <= cert["synthesis_bound"] * (1 + 1e-3)


def test_lemma1_reproduces_extraction_surrogate_numbers(nominal8):
    """Extraction 4.2 (surrogate C, order 8): gamma_nom 2.6286, grid worst case 77.27 at Delta_1, max |u| 30.7 V,
    ||H_ref||^2 186.16 (its solver was also Clarabel; tolerances cover the last printed digit)."""
    d = nominal8["details"]
    assert nominal8["certificate"]["synthesis_bound"] == pytest.approx(2.6286, rel=5e-4)
    assert nominal8["gamma_lower"] == pytest.approx(77.27, rel=5e-4) == nominal8["grid_worst_case"]
    assert d["worst_index"] == 0  # Delta_1
    assert d["max_abs_u"] == pytest.approx(30.7, abs=0.05)
    assert nominal8["no_pulse_cost"] == pytest.approx(186.16, rel=1e-4)
    # the paper's Thm 1 bound implies ||y_ref||^2 >= 143.68 (extraction 3.3): the surrogate is consistent
    assert nominal8["no_pulse_cost"] > 143.68
    # the nominal optimum is fragile, as in the paper (189.53 / 0.1172 = 1617 there)
    assert nominal8["gamma_lower"] / nominal8["nominal_cost"] > 20


def test_truncated_lemma1_pulse_stays_certified(nominal8):
    """Issue 12: the 800 returned samples cost 2.62901 on the nominal model, above gamma_nom 2.62849 of the
    untruncated filter; the nominal_bound covers them. Its parts (single model: exact) against a long
    simulation: tau = energy of the cut tail through H, sigma = error energy of the uncut pulse after the cut."""
    cert = nominal8["certificate"]
    assert nominal8["nominal_cost"] == pytest.approx(2.62901, abs=2e-5)
    assert cert["synthesis_bound"] == pytest.approx(2.62849, abs=2e-5)
    assert cert["synthesis_bound"] < nominal8["nominal_cost"]
    assert nominal8["nominal_cost"] <= nominal8["nominal_bound"]
    f, n_long, K = nominal8["details"]["filter"], 40000, 800
    num, den = channel.transfer_function()
    u = truncate(f["A"], f["B"], f["C"], f["D"], n_long).samples
    y_ref = pulse_response(*_reference8(), n_long)
    e = lfilter(num, den, u) - y_ref
    tail = lfilter(num, den, np.r_[np.zeros(K), u[K:]])
    t = cert["truncation"]
    assert t["exact"] and t["tail_input_norm"] == pytest.approx(np.sqrt(np.sum(tail ** 2)), rel=1e-6)
    assert t["tail_error_norm"] == pytest.approx(np.sqrt(np.sum(e[K:] ** 2)), rel=1e-6)
    assert cert["bound"] == pytest.approx(cert["filter_bound"] + 2 * t["tail_input_norm"] * t["tail_error_norm"]
                                          + t["tail_input_norm"] ** 2, rel=1e-12)
    assert np.sum(e ** 2) <= cert["filter_bound"]


def _reference8():
    ref = reference_for(PulseRequest(method="nominal", plant_preset="khalate2012").validate())
    return ref.A, ref.B, ref.C


def test_short_truncation_is_certified_not_refused():
    """Cut to 150 samples the Lemma 1 pulse costs far more than gamma_nom; the returned bound still covers the
    returned samples (it used to be refused)."""
    r = _design("nominal", SMALL, pulse_length=150)
    assert r["success"] and len(r["waveform"]) == 150
    assert r["nominal_cost"] > 1.05 * r["certificate"]["synthesis_bound"]
    assert r["nominal_cost"] <= r["nominal_bound"]


def test_theorem1_infeasible_on_printed_polytope():
    """Issue 12: robust-common on the printed vertices answers success=False with the rate and the dual
    certificate and points to robust-pdlf, for any reference order (the condition does not depend on it)."""
    for order in (0, SMALL):
        r = design_pulse(PulseRequest(method="robust-common", plant_preset="khalate2012", reference_order=order),
                         cache=False)
        assert r["success"] is False and THEOREM1_INFEASIBLE in r["message"] and "robust-pdlf" in r["message"]
        assert r["waveform"] == [] and r["gamma_upper"] is None and r["gamma_lower"] is None
        qs = r["certificate"]["quadratic_stability"]
        assert r["certificate"]["kind"] == "infeasible" and r["solver_status"] == "infeasible"
        assert qs["contraction_rate"] == pytest.approx(1.000885, abs=1e-6) and qs["dual_margin"] > 0


def test_theorem1_on_half_polytope_certified_and_chain(half):
    """Half-size vertices: quadratically stable (rate 0.9928), Theorem 1 runs and its strictly feasible bound is
    quoted; the chain gamma_UB(Thm 2) <= gamma_UB(Thm 1) <= ||H_ref||^2 (Theorem 2 contains Theorem 1) holds for the
    synthesis bounds; the analysis of each returned pulse certifies no more than its synthesis bound (within the
    solver's gap plus the cut tail)."""
    c1, c2 = half["robust-common"]["certificate"], half["robust-pdlf"]["certificate"]
    assert c1["quadratic_stability"]["stable"]
    assert c1["quadratic_stability"]["contraction_rate"] == pytest.approx(0.9928, abs=5e-5)
    assert c1["synthesis_bound"] is not None and c2["synthesis_bound"] is not None
    no_pulse = half["robust-common"]["no_pulse_cost"]
    assert c2["synthesis_bound"] <= c1["synthesis_bound"] * (1 + TOL_GAP) <= no_pulse
    for r in (half["robust-common"], half["robust-pdlf"]):
        c = r["certificate"]
        assert c["filter_bound"] <= c["synthesis_bound"] * (1 + TOL_GAP) and c["lmi_margin"] > LMI_MARGIN
        assert r["gamma_lower"] <= r["gamma_upper"] == c["bound"]


@pytest.mark.parametrize("case", [("small", "robust-pdlf"), ("half", "robust-common"), ("half", "robust-pdlf")])
def test_lower_bound_and_vertex_costs_below_certificate(small, half, case):
    """Invariant 2: gamma_LB <= gamma_UB and every vertex cost <= gamma_UB for the returned samples; the JSON
    says what is certified and nothing else (no nominal_bound for a robust design)."""
    r = {"small": small, "half": half}[case[0]][case[1]]
    gamma = r["gamma_upper"]
    assert r["gamma_lower"] == r["grid_worst_case"] <= gamma
    assert max(r["vertex_costs"]) <= gamma and len(r["vertex_costs"]) == 4
    assert r["nominal_cost"] <= r["gamma_lower"] + 1e-9
    assert r["nominal_bound"] is None and r["certificate"]["kind"] == "robust" and r["cached"] is False
    assert r["certificate"]["covers"].startswith("the returned 800 samples on every model of the vertex polytope")


def test_filter_and_tail_certificates_cover_the_grid(small):
    """Re-certification of the Theorem 2 pulse: the untruncated filter's exact costs on the whole masked grid are
    below filter_bound, and the cut tail's output norm ||H(Delta) F_tail|| at every grid point below tau."""
    req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012", reference_order=SMALL).validate()
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators,
                        reference_for(req))
    grid = polytope_grid(req.vertex_numerators, req.vertex_denominators, 101)
    A_g, B_g = model.plants(grid.coefficients[:, :5], grid.coefficients[:, 5:])
    f, u = small["robust-pdlf"]["details"]["filter"], model.input_scale
    sol = FilterSolution(f["A"], f["B"], f["C"] / u, f["D"] / u, 0.0, "", 0.0, "", 0.0)
    cert, scale = small["robust-pdlf"]["certificate"], model.ref_norm_sq
    assert np.max(generator_costs(filter_generator(model, sol), A_g, B_g, model.C_S)) * scale <= cert["filter_bound"]
    A_t, B_t, C_t, D_t = tail_filter((sol.A, sol.B, sol.C, sol.D), 800)
    tau_sq = generator_costs((A_t, B_t, C_t, D_t, np.zeros(A_t.shape[0])), A_g, B_g, model.C_S)  # no reference
    assert np.sqrt(np.max(tau_sq) * scale) <= cert["truncation"]["tail_input_norm"]


def test_theorem1_single_nominal_vertex_equals_lemma1(small):
    """Theorem 1 with the single vertex Delta = 0 is Lemma 1 (one matrix is always quadratically stable)."""
    num, den = channel.transfer_function()
    one = _design("robust-common", SMALL, vertex_numerators=[num.tolist()], vertex_denominators=[den.tolist()])
    lemma1 = small["nominal"]
    assert one["certificate"]["synthesis_bound"] == pytest.approx(lemma1["certificate"]["synthesis_bound"], rel=1e-4)
    assert one["gamma_upper"] == pytest.approx(lemma1["nominal_bound"], rel=1e-3)
    assert one["nominal_cost"] == pytest.approx(lemma1["nominal_cost"], rel=1e-3)
    assert one["vertex_costs"] == [pytest.approx(one["nominal_cost"])]


def test_all_filters_stable_and_truncation_tail(small, half, nominal8):
    """Invariant 5: max |eig(A_F)| < 1 and u(k) -> 0; the reported tail energy beyond the 800 returned
    samples equals that of the filter's pulse response continued to 40000 samples, and is negligible
    for Lemma 1 and Theorem 2."""
    cases = [*small.items(), *(("half " + k, v) for k, v in half.items()), ("nominal8", nominal8)]
    for name, r in cases:
        d, f = r["details"], r["details"]["filter"]
        assert f["pole_radius"] < 1.0
        assert f["order"] == 4 + (8 if name == "nominal8" else SMALL)
        u = np.asarray(r["waveform"])
        long = truncate(f["A"], f["B"], f["C"], f["D"], 40000).samples
        np.testing.assert_allclose(u, long[:800], rtol=1e-9, atol=1e-12)
        assert d["tail_energy"] == pytest.approx(np.sum(long[800:] ** 2), rel=1e-6, abs=1e-12)
        assert np.abs(u[-50:]).max() < np.abs(u).max()
        if "common" not in name:
            assert d["tail_fraction"] < 1e-3


def test_corrected_recovery_24_stable_printed_is_not(small):
    """Theta_F = Z M^-1 (24 corrected) gives a stable filter whose costs respect gamma_UB; the printed order
    M^-1 Z (transpose fixed) gives a filter that is unstable or violates the certificate (extraction A8)."""
    req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012", reference_order=SMALL).validate()
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators,
                        reference_for(req))
    sol = synthesise("robust-pdlf", model)
    raw = sol.raw
    grid = polytope_grid(req.vertex_numerators, req.vertex_denominators, 31)
    A_g, B_g = model.plants(grid.coefficients[:, :5], grid.coefficients[:, 5:])

    def worst(A, B, C, D):
        f = FilterSolution(A, B, C, D, sol.gamma, "", 0.0, "", 0.0)
        return float(np.max(generator_costs(filter_generator(model, f), A_g, B_g, model.C_S)))

    corrected = recover(raw["Z"], raw["L11"], raw["L13"], raw["L31"], raw["L33"])
    np.testing.assert_allclose(corrected[0], sol.A)
    assert np.max(np.abs(np.linalg.eigvals(corrected[0]))) < 1.0
    assert worst(*corrected[:4]) <= sol.gamma * (1 + TOL_GAP)
    n = model.n
    M = np.block([[raw["L11"].T, raw["L31"].reshape(-1, 1)], [raw["L13"].reshape(1, -1), np.array([[raw["L33"]]])]])
    printed = np.linalg.solve(M, raw["Z"])
    A_p, B_p, C_p, D_p = printed[:n, :n], printed[:n, n], printed[n, :n], float(printed[n, n])
    radius = np.max(np.abs(np.linalg.eigvals(A_p)))
    assert radius >= 1.0 or worst(A_p, B_p, C_p, D_p) > sol.gamma * (1 + TOL_GAP)


def test_fir_voltage_bound_respected(small):
    """FIR with |u| <= 40 V: the bound holds, the worst case is no better than the unbounded FIR's; there is no
    LMI certificate for FIR (fir.py): gamma_upper is absent and grid_worst_case is what was reached."""
    free = _design("fir", SMALL)
    bounded = _design("fir", SMALL, voltage_limit=40.0)
    u = np.asarray(bounded["waveform"])
    assert u.size == 48 and np.max(np.abs(u)) <= 40.0 * (1 + 1e-9)
    assert np.max(np.abs(free["waveform"])) > 40.0  # the bound is active
    assert bounded["gamma_lower"] >= free["gamma_lower"] * (1 - 1e-3)
    for r in (free, bounded):
        assert r["gamma_upper"] is None and r["nominal_bound"] is None and r["certificate"]["kind"] == "none"
        assert r["grid_worst_case"] == r["gamma_lower"] == max(r["vertex_costs"] + [r["gamma_lower"]])
        assert "not a bound" in r["message"]


def test_rational_pulse_above_voltage_limit_is_rejected():
    """A voltage limit below the rational pulse's peak: success=False naming the peak (not clipped)."""
    resp = design_pulse(PulseRequest(method="nominal", plant_preset="khalate2012", reference_order=SMALL,
                                     voltage_limit=1.0), cache=False)
    assert resp["success"] is False
    assert "voltage_limit" in resp["message"] and "use method 'fir'" in resp["message"]


def test_costs_against_samples_and_realisation(nominal8):
    """The costs of the returned waveform against the surrogate's 400 samples (zero beyond) and against their
    order-8 realisation, both against direct simulation of the channel TFs."""
    samples = nominal8["details"]["reference_samples"]
    n_long = 6000
    u = np.r_[nominal8["waveform"], np.zeros(n_long - 800)]
    s = np.r_[samples, np.zeros(n_long - samples.size)]
    y_ref = pulse_response(*_reference8(), n_long)
    deltas = np.vstack([[0.0, 0.0], channel.vertices()])
    on_samples, on_realisation = [], []
    for d in deltas:
        y = lfilter(*channel.transfer_function(d), u)
        on_samples.append(np.sum((y - s) ** 2))
        on_realisation.append(np.sum((y - y_ref) ** 2))
    assert nominal8["nominal_cost_samples"] == pytest.approx(on_samples[0], rel=1e-8)
    assert nominal8["vertex_costs_samples"] == pytest.approx(on_samples[1:], rel=1e-8)
    assert nominal8["nominal_cost"] == pytest.approx(on_realisation[0], rel=1e-8)
    assert nominal8["vertex_costs"] == pytest.approx(on_realisation[1:], rel=1e-8)
    assert nominal8["no_pulse_cost_samples"] == pytest.approx(187.79, abs=0.01)  # extraction 4.2: energy 187.79
    assert nominal8["reference_fit_error"] == pytest.approx(0.075, abs=5e-4)   # 7.5 %
    # the two differ by at most the realisation error (triangle inequality): 2.63 vs 4.03 here
    gap = np.sqrt(np.sum((s - y_ref) ** 2))
    for a, b in zip([nominal8["nominal_cost"]] + nominal8["vertex_costs"],
                    [nominal8["nominal_cost_samples"]] + nominal8["vertex_costs_samples"]):
        assert abs(np.sqrt(a) - np.sqrt(b)) <= gap
    assert nominal8["nominal_cost_samples"] > 1.5 * nominal8["nominal_cost"]


def test_paper_realisation_reproduces_extraction_theorem2(nominal8):
    """With the paper's eq. (4) realisation of the vertex plants, Theorem 2 on surrogate C (order 8) gives the
    extraction's trial numbers (4.2): UB 69.47, LB 48.61, nominal 28.26; the returned samples are certified within
    0.2 % of the synthesis bound. The service's observer-canonical realisation certifies a lower bound (48.45,
    bench) for the same TF polytope: the slack certificate is not invariant under the Delta-dependent change of
    coordinates between the two. Lemma 1 (exact) is."""
    req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012").validate()
    r = run_design(req, realisation=channel.series_realisation)
    cert = r["certificate"]
    assert cert["synthesis_bound"] == pytest.approx(69.47, rel=1e-3) and cert["realisation"] == "series_realisation"
    assert cert["synthesis_bound"] * (1 - TOL_GAP) <= r["gamma_upper"] <= cert["synthesis_bound"] * 1.002
    assert r["gamma_lower"] == pytest.approx(48.61, rel=1e-3)
    assert r["nominal_cost"] == pytest.approx(28.26, rel=1e-3)
    nominal = run_design(PulseRequest(method="nominal", plant_preset="khalate2012").validate(),
                         realisation=channel.series_realisation)
    assert nominal["certificate"]["synthesis_bound"] == pytest.approx(nominal8["certificate"]["synthesis_bound"],
                                                                      rel=1e-3)


@pytest.mark.parametrize("theorem", ["Theorem 1", "Theorem 2"])
def test_polytope_without_robust_stability_is_infeasible(theorem):
    """Two Schur vertices (eigenvalues 0.5) whose midpoint has an eigenvalue 2: no common (Theorem 1) nor
    affine (Theorem 2) Lyapunov matrix certifies the polytope, so both SDPs must end in SolveError naming
    the theorem and the infeasible status (design_pulse turns it into success=False with this message)."""
    from ilc_core.pulse.lmi_common import common_lyapunov
    from ilc_core.pulse.lmi_pdlf import parameter_dependent
    from ilc_core.pulse.sdp import SolveError

    A1 = np.array([[0.5, 3.0], [0.0, 0.5]])
    assert np.max(np.abs(np.linalg.eigvals((A1 + A1.T) / 2))) == pytest.approx(2.0)
    Bs, Br, Ct = np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 0.0])
    vertices = [(A1, Bs, Br, Ct), (A1.T, Bs, Br, Ct)]
    synth = common_lyapunov if theorem == "Theorem 1" else parameter_dependent
    with pytest.raises(SolveError, match=f"{theorem} SDP infeasible") as err:
        synth(vertices)
    assert "infeasible" in err.value.status


def test_theorem2_conic_data_is_the_lmi_of_eq21_as_cvxpy_builds_it():
    """lmi_pdlf assembles (21)-(22) in SCS's layout directly: at random points its slack s = b - A x is, block by
    block, sym(M_i) - EPS I of the cvxpy formulation of (21) (the one solved before issue 15) and W - Ct P2_i Ct^T."""
    import cvxpy as cp

    from ilc_core.pulse.lmi_pdlf import Layout, _conic_data, lmi_matrices
    from ilc_core.pulse.sdp import EPS, psd

    rng = np.random.default_rng(3)
    n, V = 3, 3
    Br, Ct = rng.standard_normal(n), rng.standard_normal(n)
    vertices = [(rng.standard_normal((n, n)), rng.standard_normal(n), Br, Ct) for _ in range(V)]
    layout = Layout.of(n, V)
    A, b, c = _conic_data(vertices, layout)
    assert A.shape == (V + V * (4 * n + 1) * (4 * n + 2) // 2, layout.size) and c[layout.W] == 1.0
    N, tri = 4 * n + 1, (4 * n + 1) * (4 * n + 2) // 2
    rows, cols = np.array([(i, j) for j in range(N) for i in range(j, N)]).T  # SCS svec: lower triangle by columns
    for _ in range(3):
        x = rng.standard_normal(layout.size)
        s, val = b - A @ x, layout.values(x)
        names = ("L11", "L12", "L22", "L13", "L31", "L32", "L33", "Z11", "Z12", "Z21", "Z22")
        var = {name: cp.Variable(val[name].shape) for name in names}
        for name in names:
            var[name].value = val[name]
        S5 = cp.bmat([[var["L11"] + var["L11"].T, var["L11"].T + var["L12"]],
                      [var["L11"] + var["L12"].T, var["L22"] + var["L22"].T]])
        S7 = cp.bmat([[var["L31"] + var["L13"].T, var["L32"] + var["L13"].T]])
        for v, ((At, Bs, _, _), Pv, Mv) in enumerate(zip(vertices, val["P"], lmi_matrices(vertices, val))):
            Bs_, Br_ = Bs.reshape(-1, 1), Br.reshape(-1, 1)
            P = cp.Variable((2 * n, 2 * n), symmetric=True)
            P.value = Pv
            S4 = -cp.bmat([[var["Z11"].T, var["Z21"].T @ Bs_.T + var["L12"] @ At.T + var["L13"] @ Br_.T],
                           [var["Z11"].T, var["Z21"].T @ Bs_.T + var["L22"] @ At.T + var["L13"] @ Br_.T]])
            S6 = -cp.bmat([[var["Z12"].T, var["Z22"] @ Bs_.T + var["L32"] @ At.T + var["L33"] @ Br_.T]])
            lmi = psd(cp.bmat([[P, S4.T, S6.T], [S4, S5 - P, S7.T], [S6, S7, 2 * var["L33"] - 1]]))
            reference = lmi.args[0].value  # sym(M_i) - EPS I
            block = s[V + v * tri:V + (v + 1) * tri] / np.where(rows == cols, 1.0, np.sqrt(2.0))
            M = np.zeros((N, N))
            M[rows, cols] = M[cols, rows] = block
            np.testing.assert_allclose(M, reference, rtol=0, atol=1e-12)
            np.testing.assert_allclose(Mv - EPS * np.eye(N), reference, rtol=0, atol=1e-12)
            assert s[v] == pytest.approx(val["W"] - Ct @ Pv[n:, n:] @ Ct, abs=1e-12)

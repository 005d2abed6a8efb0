"""Pulse synthesis (Lemma 1, Theorem 1, corrected Theorem 2, FIR): the invariants of extraction 3.3.

The paper's y_ref (its ref. [7]) is not available, so none of its six cost values (0.1172, 189.53, 104.27,
143.68, 52.21, 70.82) can be reproduced: every design here tracks the documented surrogate reference
(extraction 4.2). What is compared with numbers: Lemma 1 against an independent long-FIR least-squares
optimum, and the extraction's own surrogate-C trial numbers for Lemma 1 (gamma_nom 2.6286, F_opt grid
worst case 77.27 at Delta_1, max |u| 30.7 V), which use the same recipe. The robust invariants hold for
any reference, so they are checked on the order-2 realisation of the surrogate (n = 6: seconds instead of
minutes per SDP); the order-8 robust designs are timed in bench/bench_pulse.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve

from ilc_core.pulse.design import filter_generator, reference_for, run_design, synthesise
from ilc_core.pulse.fir import quadratic_cost
from ilc_core.pulse.grid import polytope_grid
from ilc_core.pulse.h2 import generator_costs
from ilc_core.pulse.lmi_pdlf import recover
from ilc_core.pulse.model import build_model, observer_canonical
from ilc_core.pulse.request import PulseRequest
from ilc_core.pulse.sdp import FilterSolution
from sim_plants.inkjet import channel

RTOL = 1e-3  # certificate tolerance of design.py (solver accuracy)
SMALL = 2    # reference order for the robust invariants


def _design(method: str, order: int = 0, **fields) -> dict:
    return run_design(PulseRequest(method=method, plant_preset="khalate2012", reference_order=order,
                                   **fields).validate())


@pytest.fixture(scope="module")
def small():
    """Lemma 1, Theorem 1 and Theorem 2 on the order-2 surrogate reference (full polytope)."""
    return {m: _design(m, SMALL) for m in ("nominal", "robust-common", "robust-pdlf")}


@pytest.fixture(scope="module")
def nominal8():
    return _design("nominal")


def test_lemma1_equals_long_fir_least_squares(nominal8):
    """Invariant 1: gamma_nom (Lemma 1) = nominal cost of F_opt = min_u ||y_ref - h * u||^2 (N = 2000) within 0.5 %."""
    req = PulseRequest(method="nominal", plant_preset="khalate2012").validate()
    ref = reference_for(req)
    A, B, C = observer_canonical(req.numerator, req.denominator)
    R, c = quadratic_cost(A[0], B[0], C, ref.A, ref.B, ref.C, 2000)
    beta = solve(R, c, assume_a="pos")
    fir_ls = ref.norm_sq - c @ beta
    assert nominal8["gamma_upper"] == pytest.approx(fir_ls, rel=5e-3)
    assert nominal8["nominal_cost"] == pytest.approx(fir_ls, rel=5e-3)
    assert nominal8["nominal_cost"] == pytest.approx(nominal8["gamma_upper"], rel=RTOL)


def test_lemma1_reproduces_extraction_surrogate_numbers(nominal8):
    """Extraction 4.2 (surrogate C, order 8): gamma_nom 2.6286, grid worst case 77.27 at Delta_1, max |u| 30.7 V,
    ||H_ref||^2 186.16 (its solver was also Clarabel; tolerances cover the last printed digit)."""
    d = nominal8["details"]
    assert nominal8["gamma_upper"] == pytest.approx(2.6286, rel=5e-4)
    assert nominal8["gamma_lower"] == pytest.approx(77.27, rel=5e-4)
    assert d["worst_index"] == 0  # Delta_1
    assert d["max_abs_u"] == pytest.approx(30.7, abs=0.05)
    assert nominal8["no_pulse_cost"] == pytest.approx(186.16, rel=1e-4)
    # the paper's Thm 1 bound implies ||y_ref||^2 >= 143.68 (extraction 3.3): the surrogate is consistent
    assert nominal8["no_pulse_cost"] > 143.68
    # the nominal optimum is fragile, as in the paper (189.53 / 0.1172 = 1617 there)
    assert nominal8["gamma_lower"] / nominal8["nominal_cost"] > 20


@pytest.mark.parametrize("method", ["robust-common", "robust-pdlf"])
def test_lower_bound_and_vertex_costs_below_certificate(small, method):
    """Invariant 2: gamma_LB <= gamma_UB and every vertex cost <= gamma_UB (the pulse and its filter)."""
    r = small[method]
    gamma = r["gamma_upper"]
    assert r["gamma_lower"] <= gamma * (1 + RTOL)
    assert max(r["vertex_costs"]) <= gamma * (1 + RTOL)
    assert len(r["vertex_costs"]) == 4
    assert max(r["details"]["filter_costs"]["vertices"]) <= gamma * (1 + RTOL)
    assert r["details"]["filter_costs"]["grid_worst"] <= gamma * (1 + RTOL)
    assert r["nominal_cost"] <= r["gamma_lower"] + 1e-9


def test_theorem2_below_theorem1_below_no_pulse(small):
    """Invariant 3: gamma_UB(Thm 2) <= gamma_UB(Thm 1) <= ||H_ref||^2; the collapse flag is consistent."""
    g1, g2 = small["robust-common"]["gamma_upper"], small["robust-pdlf"]["gamma_upper"]
    no_pulse = small["robust-common"]["no_pulse_cost"]
    assert g2 <= g1 * (1 + RTOL)
    assert g1 <= no_pulse * (1 + RTOL)
    for r in small.values():
        assert r["details"]["collapsed"] == (r["gamma_upper"] >= 0.98 * no_pulse)
    # Thm 2 improves on the nominal-optimal pulse's worst case (extraction 3.3 item 4: held in all surrogates)
    assert small["robust-pdlf"]["gamma_lower"] < small["nominal"]["gamma_lower"]


def test_theorem1_single_nominal_vertex_equals_lemma1(small):
    """Theorem 1 with the single vertex Delta = 0 is Lemma 1."""
    num, den = channel.transfer_function()
    one = _design("robust-common", SMALL, vertex_numerators=[num.tolist()], vertex_denominators=[den.tolist()])
    assert one["gamma_upper"] == pytest.approx(small["nominal"]["gamma_upper"], rel=1e-4)
    assert one["nominal_cost"] == pytest.approx(small["nominal"]["nominal_cost"], rel=1e-3)
    assert one["vertex_costs"] == [pytest.approx(one["nominal_cost"])]


def test_all_filters_stable_and_truncation_tail(small, nominal8):
    """Invariant 5: max |eig(A_F)| < 1 and u(k) -> 0; the reported tail energy beyond the 800 returned
    samples equals that of the filter's pulse response continued to 40000 samples, and is negligible
    for Lemma 1 and Theorem 2 (the collapsed Theorem 1 filter has a slow pole but a tiny pulse)."""
    from ilc_core.pulse.waveform import truncate

    for name, r in [*small.items(), ("nominal8", nominal8)]:
        d, f = r["details"], r["details"]["filter"]
        assert f["pole_radius"] < 1.0
        assert f["order"] == 4 + (8 if name == "nominal8" else SMALL)
        u = np.asarray(r["waveform"])
        long = truncate(f["A"], f["B"], f["C"], f["D"], 40000).samples
        np.testing.assert_allclose(u, long[:800], rtol=1e-9, atol=1e-12)
        assert d["tail_energy"] == pytest.approx(np.sum(long[800:] ** 2), rel=1e-6, abs=1e-12)
        assert np.abs(u[-50:]).max() < np.abs(u).max()
        if name != "robust-common":
            assert d["tail_fraction"] < 1e-4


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
    assert worst(*corrected[:4]) <= sol.gamma * (1 + RTOL)
    n = model.n
    M = np.block([[raw["L11"].T, raw["L31"].reshape(-1, 1)], [raw["L13"].reshape(1, -1), np.array([[raw["L33"]]])]])
    printed = np.linalg.solve(M, raw["Z"])
    A_p, B_p, C_p, D_p = printed[:n, :n], printed[:n, n], printed[n, :n], float(printed[n, n])
    radius = np.max(np.abs(np.linalg.eigvals(A_p)))
    assert radius >= 1.0 or worst(A_p, B_p, C_p, D_p) > sol.gamma * (1 + RTOL)


def test_fir_voltage_bound_respected(small):
    """FIR with |u| <= 40 V: the bound holds, the worst case is no better than the unbounded FIR's, and the
    reported gamma_upper is the grid worst case (no LMI certificate for FIR, see fir.py)."""
    free = _design("fir", SMALL)
    bounded = _design("fir", SMALL, voltage_limit=40.0)
    u = np.asarray(bounded["waveform"])
    assert u.size == 48 and np.max(np.abs(u)) <= 40.0 * (1 + 1e-9)
    assert np.max(np.abs(free["waveform"])) > 40.0  # the bound is active
    assert bounded["gamma_lower"] >= free["gamma_lower"] * (1 - RTOL)
    for r in (free, bounded):
        assert r["gamma_upper"] == pytest.approx(r["gamma_lower"])
        assert max(r["vertex_costs"]) <= r["gamma_upper"]


def test_rational_pulse_above_voltage_limit_is_rejected():
    """A voltage limit below the rational pulse's peak: success=False naming the peak (not clipped)."""
    from ilc_core.pulse.request import design_pulse

    resp = design_pulse(PulseRequest(method="nominal", plant_preset="khalate2012", reference_order=SMALL,
                                     voltage_limit=1.0), cache=False)
    assert resp["success"] is False
    assert "voltage_limit" in resp["message"] and "use method 'fir'" in resp["message"]


def test_paper_realisation_reproduces_extraction_theorem2(nominal8):
    """With the paper's eq. (4) realisation of the vertex plants, Theorem 2 on surrogate C (order 8) gives the
    extraction's trial numbers (4.2): UB 69.47, LB 48.61, nominal 28.26. The service's observer-canonical
    realisation certifies a lower bound (48.45, bench) for the same TF polytope: the slack certificate is
    not invariant under the Delta-dependent change of coordinates between the two. Lemma 1 (exact) is."""
    req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012").validate()
    r = run_design(req, realisation=channel.series_realisation)
    assert r["gamma_upper"] == pytest.approx(69.47, rel=1e-3)
    assert r["gamma_lower"] == pytest.approx(48.61, rel=1e-3)
    assert r["nominal_cost"] == pytest.approx(28.26, rel=1e-3)
    nominal = run_design(PulseRequest(method="nominal", plant_preset="khalate2012").validate(),
                         realisation=channel.series_realisation)
    assert nominal["gamma_upper"] == pytest.approx(nominal8["gamma_upper"], rel=1e-3)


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

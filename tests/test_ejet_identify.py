"""E-jet identification routines (Spiegel eq. 2.24-2.29, 2.44-2.46, Sec. 2.3.2.3), tested on
data generated from known parameters (the dissertation publishes no data): each routine
recovers them within 1 %."""

import numpy as np
import pytest

from sim_plants.ejet import identify as ident
from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.pwa import PwaDropletParams, simulate
from sim_plants.ejet.setup import nominal_pulse
from sim_plants.ejet.truth import TruthSimulator

T = 5e-5


@pytest.fixture(scope="module")
def p():
    return EjetParams.from_file()


def test_grid_search_recovers_buildup_coefficients(p):
    true = p.replace(c_rI=8.5, c_dE=0.47)
    rng = np.random.default_rng(1)
    experiments = []
    for V_h in (1100.0, 1150.0):
        V2 = np.where(np.arange(40) * T < 2e-3, V_h**2, p.V_l**2)
        traj = TruthSimulator(true, 40).simulate(V2)
        noisy_Q = traj.Q + 2e-14 * rng.standard_normal(traj.Q.size)
        experiments.append(ident.BuildupExperiment(V2, noisy_Q, traj.location == 1))
    fit = ident.grid_search_buildup(p, experiments, np.linspace(7.0, 10.0, 5), np.linspace(0.41, 0.53, 5))
    assert fit["c_rI"] == pytest.approx(8.5, rel=0.01)
    assert fit["c_dE"] == pytest.approx(0.47, rel=0.01)
    assert fit["errors"].shape == (5, 5) and np.argmin(fit["errors"]) == np.argmin(np.abs(fit["errors"] - fit["error"]))


def _second_order(a1, a0, b, u, rng, noise):
    dQ = np.zeros(u.size)
    dQ[0], dQ[1] = 3e-12, 2.5e-12
    for k in range(u.size - 2):
        dQ[k + 2] = a1 * dQ[k + 1] + a0 * dQ[k] + b * u[k]
    return dQ + noise * rng.standard_normal(u.size)


def test_flow_least_squares_and_pole_final_value_conversion():
    p_s = np.array([-4000.0, -6000.0])
    p_z = np.exp(p_s * T)
    a1, a0 = p_z.sum(), -p_z.prod()
    a_Q0 = -p_s.prod()
    b_Q = 4.08e-10
    b_d = b_Q * (a1 + a0 - 1) / a_Q0  # final value (2.27) solved for b~
    rng = np.random.default_rng(2)
    us = [np.where(np.arange(60) < 15, 0.0, 525.0**2 - 1150.0**2) + 1e4 * rng.standard_normal(60) for _ in range(4)]
    dQs = [_second_order(a1, a0, b_d, u, rng, 1e-16) for u in us]
    fit = ident.fit_flow_jetting(dQs, us)
    assert fit == pytest.approx((a1, a0, b_d), rel=0.01)
    a_Q1c, a_Q0c, b_Qc = ident.flow_continuous(*fit, T)
    assert a_Q1c == pytest.approx(p_s.sum(), rel=0.01) and a_Q0c == pytest.approx(a_Q0, rel=0.01)
    assert b_Qc == pytest.approx(b_Q, rel=0.01)
    # DC gains agree exactly for the exact discrete coefficients (2.27)
    c = ident.flow_continuous(a1, a0, b_d, T)
    assert -c[2] / c[1] == pytest.approx(b_d / (1 - a1 - a0), rel=1e-10)


def test_flow_conversion_rejects_unstable_poles():
    with pytest.raises(ValueError, match="no stable continuous"):
        ident.flow_continuous(2.1, -1.0, 1.0, T)


def _first_order(a, b, u, h0):
    h = np.zeros(u.size)
    h[0] = h0
    for k in range(u.size - 1):
        h[k + 1] = a * h[k] + b * u[k]
    return h


def test_meniscus_constrained_least_squares(p):
    h_N, h_star, V_h, V_l = p.h_N, p.h_star, p.V_h, p.V_l
    u = np.where(np.arange(40) < 10, 0.0, V_l**2 - V_h**2)
    g = np.array([h_N - 0.95 * h_star, V_h**2 - V_l**2])
    c = h_N - 0.95 * h_star
    # feasible truth: recovered as is
    a, b = 0.88, -4.2e-11 * 0.12 / 0.1
    assert g @ [a, b] < c
    fit = ident.fit_meniscus_jetting([_first_order(a, b, u, 120e-6)], [u], h_N, h_star, V_h, V_l)
    assert fit == pytest.approx((a, b), rel=0.01)
    # infeasible truth (final value below 0.95 h*): the fit lies on the constraint (2.46)
    a, b = 0.88, -0.5 * (0.95 * h_star - h_N) * 0.12 / (V_h**2 - V_l**2)
    assert g @ [a, b] > c
    fit = ident.fit_meniscus_jetting([_first_order(a, b, u, 120e-6)], [u], h_N, h_star, V_h, V_l)
    assert g @ np.array(fit) == pytest.approx(c, rel=1e-9)
    final = h_N + fit[1] * (V_l**2 - V_h**2) / (1 - fit[0])
    assert final == pytest.approx(0.95 * h_star, rel=1e-6)  # (2.45) active
    # (2.29) conversion
    a_h0, b_h = ident.meniscus_continuous(0.88, -5e-11, T)
    assert a_h0 == pytest.approx(np.log(0.88) / T) and -b_h / a_h0 == pytest.approx(-5e-11 / (1 - 0.88))


def test_delay_and_equilibrium_from_truth_data(p):
    V = np.sqrt(nominal_pulse(p, 120) + p.V_l**2)
    traj = TruthSimulator(p, 120).simulate(V**2)
    jet = traj.location == 2
    dh = (traj.h - p.h_N)[jet]
    # after the pulse falls the jet tip stays near the substrate for about d samples
    d = ident.identify_delay([dh], [V[jet]], p.V_l, tol=25e-6)
    assert abs(d - p.delay) <= 1
    assert ident.equilibrium_position([p.h_eq + 1e-7, p.h_eq - 1e-7]) == pytest.approx(p.h_eq)


def test_pwa_parameters_recovered():
    true = PwaDropletParams(T, t_c=30 * T, t_r=52 * T, approach=(1.55, -0.6, 2.0e-18),
                            contiguity=(1.4, -0.48, 3.0e-18), b_Qd=0.93, psi0=0.35, psi1=-1.0e-15, volume0=7.5e-15)
    rng = np.random.default_rng(3)
    Qs, Vs, Vds, us, kcs = [], [], [], [], []
    for V_h, shift in ((1150.0, 0), (1250.0, 1), (1300.0, -1), (1200.0, 2)):
        u = np.where(np.arange(120) * T < 2e-3, V_h**2 - 525.0**2, 0.0) * (1 + 0.05 * rng.standard_normal(120))
        tp = PwaDropletParams(**{**true.__dict__, "t_c": true.t_c + shift * T, "volume0": 7.5e-15 + shift * 1e-15})
        out = simulate(tp, u)
        Qs.append(out["Q"]), Vs.append(out["volume"]), Vds.append(out["droplet"]), us.append(u), kcs.append(30 + shift)
    t_c, t_r = ident.switch_times([k * T for k in kcs], [52 * T] * 4)
    assert t_c == pytest.approx(30.5 * T) and t_r == pytest.approx(52 * T)
    cont = [(np.arange(118) >= kc) & (np.arange(118) < 52) for kc in kcs]
    appr = [~m for m in cont]
    assert ident.fit_pwa_flow(Qs, us, appr) == pytest.approx(true.approach, rel=0.01)
    assert ident.fit_pwa_flow(Qs, us, cont) == pytest.approx(true.contiguity, rel=0.01)
    after_first = [(np.arange(119) > kc) & (np.arange(119) < 52) for kc in kcs]
    b_Qd = ident.fit_droplet_gain(Qs, Vds, after_first, T)
    assert b_Qd == pytest.approx(true.b_Qd, rel=0.01)
    psi0, psi1 = ident.fit_reset(Vs, Vds, Qs, kcs, b_Qd, T)
    assert psi0 == pytest.approx(true.psi0, rel=0.01) and psi1 == pytest.approx(true.psi1, rel=0.01)

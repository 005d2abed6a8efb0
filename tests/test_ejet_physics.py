"""E-jet meniscus physics (Spiegel eq. 2.6-2.20, 2.36-2.42): Chapter 2 anchors and the
equilibrium balance. Parameters from src/sim_plants/sim_plants/ejet/params.yaml (h_eq is a
surrogate, -10 um; h_N = -150 um per errata A2)."""

import math

import pytest

from sim_plants.ejet import physics as ph
from sim_plants.ejet.params import EjetParams, critical_meniscus, xi_of_critical


@pytest.fixture(scope="module")
def p():
    return EjetParams.from_file()


def test_critical_meniscus_reproduces_the_derived_anchors(p):
    c = p.critical
    assert c["alpha"] == pytest.approx(87.86e-6, abs=0.01e-6)
    assert c["beta"] == pytest.approx(24.80e-6, abs=0.01e-6)
    assert p.h_star == pytest.approx(-27.16e-6, abs=0.01e-6)
    assert c["h_c_star"] == pytest.approx(-33.57e-6, abs=0.01e-6)
    assert c["a"] == pytest.approx(7.69e-6, abs=0.01e-6)


def test_critical_hyperbola_passes_through_the_nozzle_edge(p):
    c = p.critical
    assert xi_of_critical(c["a"], c["h_c_star"], p.r_M) == pytest.approx(p.xi_star, abs=1e-6)  # (2.36)
    assert c["h_star"] == pytest.approx(c["a"] * p.xi_star + c["h_c_star"], rel=1e-12)  # (2.37)


def test_printed_positive_substrate_position_gives_no_critical_meniscus_below_the_nozzle(p):
    # errata A2: with h_N = +150 um the formula still returns a number (h_N enters squared)
    # but the log of (2.13) needs h_N < h; the sign matters only in the field model.
    c = critical_meniscus(p.gamma, -p.h_N, p.r_M, p.xi_star, p.C_statvolt, p.V_star)
    assert c["h_star"] == pytest.approx(p.h_star)
    assert ph.log_argument(p.replace(h_N=-p.h_N), p.h_eq) < 0


def test_field_correction_identity_and_value(p):
    E_eq = p.c_Eeq * ph.field_equilibrium(p)
    identity = math.sqrt((-8 * p.h_eq * p.gamma - 2 * p.g * p.L * p.r_M**2 * p.rho) / (p.epsilon * p.r_M**2))
    assert E_eq == pytest.approx(identity, rel=1e-12)
    assert E_eq == pytest.approx(2.47e7, rel=2e-3)
    assert p.c_Eeq == pytest.approx(1.377, abs=1e-3)


@pytest.mark.parametrize("c_dE", [0.44, 1.0])  # build-up and relaxation
def test_low_voltage_equilibrium_balances(p, c_dE):
    P = ph.pressures(p, p.h_eq, 0.0, p.V_l, c_dE)
    assert P["gravity"] + P["surface_tension"] + P["electric"] == pytest.approx(0.0, abs=1e-9 * P["gravity"])
    assert P["viscous"] == 0.0
    assert ph.flow_acceleration(p, p.h_eq, 0.0, p.V_l**2, c_dE) == pytest.approx(0.0, abs=1e-20)


def test_equilibrium_is_stable_in_relaxation_and_high_voltage_builds_up(p):
    # a longer meniscus at V_l is pulled back (dQ/dt < 0 means flow into the nozzle)
    assert ph.flow_acceleration(p, p.h_eq - 1e-6, 0.0, p.V_l**2, 1.0) < 0
    assert ph.flow_acceleration(p, p.h_eq, 0.0, 1150.0**2, p.c_dE) > 0
    # viscous pressure opposes the flow
    assert ph.pressures(p, p.h_eq, 1e-12, p.V_l, 1.0)["viscous"] < 0


def test_effective_radius_and_surface_tension_form(p):
    assert p.r_I == pytest.approx(118e-6, abs=0.1e-6)  # Sec. 2.2.3.1
    h = -20e-6
    assert ph.pressures(p, h, 0, p.V_l, 1)["surface_tension"] == pytest.approx(4 * p.gamma * h / p.r_M**2)  # (2.20)

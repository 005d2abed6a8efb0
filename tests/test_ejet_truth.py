"""Truth simulator of the e-jet ejection (Spiegel Sec. 2.2): hybrid automaton, resets (2.43),
input delay (2.30), validity errors. Jetting coefficients, Q_f, d and h_eq are the documented
surrogates of src/sim_plants/sim_plants/ejet/params.yaml."""

import numpy as np
import pytest

from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.setup import nominal_pulse
from sim_plants.ejet.truth import EjetValidityError, TruthSimulator

N = 293  # 14.65 ms at 50 us
T_S = 5e-5


@pytest.fixture(scope="module")
def p():
    return EjetParams.from_file()


@pytest.fixture(scope="module")
def nominal(p):
    return TruthSimulator(p, N).simulate(nominal_pulse(p, N) + p.V_l**2)


def test_one_subcritical_ejection_in_order(p, nominal):
    loc = nominal.location
    changes = loc[np.flatnonzero(np.diff(loc)) + 1]
    assert list(changes) == [2, 3]  # build-up -> jetting -> relaxation, once
    assert nominal.transition_time(2) < 2e-3  # subcritical: jetting starts while the pulse is high
    assert 1e-15 < nominal.deposited_volume < 20e-15  # a few pL
    assert nominal.h[-1] == pytest.approx(p.h_eq, abs=0.2e-6)  # relaxes back to equilibrium


def test_volume_is_the_paraboloid_volume_in_build_up(p, nominal):
    build = nominal.location == 1
    parab = -0.5 * np.pi * p.r_M**2 * nominal.h[build]  # (2.17)
    assert np.max(np.abs(nominal.volume[build] - parab)) < 1e-6 * np.max(np.abs(parab))


def test_outputs_continuous_across_resets(p, nominal):
    # (2.43) keeps y = [h, Q] continuous; h moves fast in jetting, so compare with its rate
    for k in (np.flatnonzero(np.diff(nominal.location)) + 1):
        dQ = abs(nominal.Q[k] - nominal.Q[k - 1])
        assert dQ < 0.2 * np.max(np.abs(nominal.Q))
    jet = np.flatnonzero(nominal.location == 2)
    assert nominal.h[jet].min() > p.h_N  # jet tip never beyond the substrate


def test_constant_low_voltage_stays_at_equilibrium(p):
    traj = TruthSimulator(p, 40).simulate(np.full(40, p.V_l**2))
    assert np.all(traj.location == 1)
    assert np.max(np.abs(traj.h - p.h_eq)) < 1e-12
    assert np.max(np.abs(traj.Q)) < 1e-20


def test_meniscus_reads_the_input_d_samples_late_in_jetting(p, nominal):
    V2 = nominal_pulse(p, N) + p.V_l**2
    k0 = int(np.flatnonzero(nominal.location == 2)[0]) + 4  # well inside jetting
    bumped = V2.copy()
    bumped[k0] *= 0.9
    other = TruthSimulator(p, N).simulate(bumped)
    dh, dQ = np.abs(other.h - nominal.h), np.abs(other.Q - nominal.Q)
    assert np.all(dh[: k0 + p.delay + 1] == 0) and dh[k0 + p.delay + 1] > 0  # u(t - d T_s), eq. 2.30
    assert dQ[k0 + 1] > 0  # the flow reacts at once (eq. 2.31)


def test_meniscus_beyond_substrate_raises_with_location_and_time(p):
    V2 = np.full(N, 1500.0**2)  # held above V_h: the jetting meniscus model overshoots h_N
    with pytest.raises(EjetValidityError, match=r"jetting at t = [0-9.]+ ms: meniscus at or beyond") as exc:
        TruthSimulator(p, N).simulate(V2)
    assert exc.value.location == 2 and 0 < exc.value.time < N * T_S


def test_second_ejection_raises(p):
    V2 = nominal_pulse(p, N) + p.V_l**2
    V2[120:160] = 1150.0**2  # a second pulse at 6 ms
    with pytest.raises(EjetValidityError, match="jetting entered again from relaxation") as exc:
        TruthSimulator(p, N).simulate(V2)
    assert exc.value.time > 6e-3


def test_start_beyond_the_critical_meniscus_raises(p):
    with pytest.raises(EjetValidityError, match="jetting before build-up ends"):
        TruthSimulator(p.replace(h_eq=-30e-6), N)


def test_bad_voltage_input_is_rejected(p):
    sim = TruthSimulator(p, 10)
    with pytest.raises(ValueError, match="finite non-negative"):
        sim.simulate(np.full(10, -1.0))
    with pytest.raises(ValueError, match="finite non-negative"):
        sim.simulate(np.full(9, p.V_l**2))


def test_rk4_step_is_converged(p):
    # halving the RK4 step changes the sampled volume far less than the model-error effects
    V2 = nominal_pulse(p, 80) + p.V_l**2
    a = TruthSimulator(p, 80, rk4_step=1e-7).simulate(V2)
    b = TruthSimulator(p, 80, rk4_step=5e-8).simulate(V2)
    assert np.array_equal(a.location, b.location)
    assert np.max(np.abs(a.volume - b.volume)) < 1e-3 * np.max(a.volume)

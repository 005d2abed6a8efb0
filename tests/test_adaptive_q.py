"""Adaptive Q-filter law (Bristow eq. 5, 12-15): dwell, first update, certificates, state, bad input.

The plant here is the lifted control model itself plus a fixed disturbance (eq. 3), small N.
"""

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from ilc_core.law import LawError
from ilc_core.laws.adaptive_q import AdaptiveQConfig, AdaptiveQLaw
from ilc_core.laws.pd import PDTypeLaw
from ilc_core.lifted import LiftedLTI
from ilc_core.persist import load_state, save_state

T = 1e-3
N = 600


def model(n=N):
    wn = 2 * np.pi * 20
    num, den, _ = cont2discrete(([wn**2], [1, 1.4 * wn, wn**2]), T, "zoh")
    return LiftedLTI.from_transfer_function(num.ravel(), den, n, T)


def reference(n=N):
    t = np.arange(n) * T
    return 1e-3 * (1 - np.cos(2 * np.pi * t / (n * T))) + 2e-5 * np.sin(2 * np.pi * 40 * t) * (t > 0.3)


def make(**cfg):
    base = dict(dwell=5, pseudo_half_width=64, sten_half_width=20, smoothing_time=0.01)
    return AdaptiveQLaw(reference(), model(), 0.5, 5.0, AdaptiveQConfig(**{**base, **cfg}))


def run(law, trials, m=None):
    m = m or model()
    d = 1e-5 * np.sign(np.sin(np.linspace(0, 6, N)))
    u = law.initial_input()
    errors = []
    for _ in range(trials):
        y = m.simulate(u) + d
        errors.append(np.sqrt(np.mean((law.reference - y) ** 2)))
        u = law.update(u, y)
    return u, errors


def test_dwell_and_first_update_raise_bandwidth_where_the_error_is():
    law = make()
    run(law, 4)
    assert law.switch_trials.size == 0 and np.all(law.omega == law.config.omega0)
    run(law, 1)
    assert list(law.switch_trials) == [4] and law.switches == 1 and law.since_switch == 0
    assert np.all(law.omega >= law.config.omega0 - 1e-9)
    late, early = law.omega[350:550].mean(), law.omega[50:250].mean()
    assert late > early  # the 40 Hz error component lives after t = 0.3 s
    run(law, 10)
    assert list(law.switch_trials) == [4, 9, 14]


def test_adaptation_lowers_the_error_and_noncausal_name():
    law = make()
    _, errors = run(law, 40)
    assert errors[-1] < 0.1 * errors[0]
    assert make(causal=False, certificate="none").name == "adaptive-q-noncausal"


def test_state_round_trip_through_persist(tmp_path):
    law = make()
    u, _ = run(law, 12)
    save_state(tmp_path / "s.npz", law.get_state())
    twin = make()
    twin.set_state(load_state(tmp_path / "s.npz"))
    for key in ("omega", "omega_prev", "sten_prev", "switch_trials", "switch_accepted"):
        np.testing.assert_array_equal(getattr(twin, key), getattr(law, key))
    assert twin.since_switch == law.since_switch and twin.trial == law.trial and twin.message == law.message
    y = model().simulate(u)
    for _ in range(5):  # identical futures, across the next switch
        a, b = law.update(u, y), twin.update(u, y)
        np.testing.assert_array_equal(a, b)
        u, y = a, model().simulate(a)
    assert law.switches == twin.switches == 3  # switches after trials 4, 9, 14


def test_refused_switch_keeps_q_and_says_so():
    # kp = 1, kd = 20: ||A^15||_2 on the model exceeds 1 at high bandwidth (extraction §4.5 table)
    cfg = AdaptiveQConfig(dwell=15, level=1e-30, pseudo_half_width=64, certificate="direct",
                          omega_max=2 * math.pi * 200, smoothing_time=0.01)
    law = AdaptiveQLaw(reference(400), model(400), 1.0, 20.0, cfg)
    omega0 = law.omega.copy()
    u, y = np.zeros(400), reference(400) * 0.5
    for _ in range(15):
        law.update(u, y)
    assert law.switch_trials.size == 1 and not law.switch_accepted[0]
    assert law.switch_certificate[0] > 1.0
    assert "refused" in law.message and "direct" in law.message
    np.testing.assert_array_equal(law.omega, omega0)
    ok = AdaptiveQLaw(reference(400), model(400), 0.5, 5.0, cfg)  # monotone gains pass the same check
    for _ in range(15):
        ok.update(u, y)
    assert ok.switch_accepted[0] and ok.switch_certificate[0] < 1.0


def test_bad_input_names_the_quantity_and_keeps_state():
    law = make()
    run(law, 6)
    before = law.get_state()
    for u, y, what in [(np.zeros(N), np.r_[np.zeros(N - 1), np.nan], "output y"),
                       (np.zeros(N - 1), np.zeros(N), "input u")]:
        with pytest.raises(LawError, match=what):
            law.update(u, y)
    bad = dict(before, omega=np.full(N, 10 * math.pi / T), trial=99)
    with pytest.raises(LawError, match="Omega"):
        law.set_state(bad)
    after = law.get_state()
    assert after.keys() == before.keys()
    for k in before:
        np.testing.assert_array_equal(after[k], before[k])
    with pytest.raises(LawError, match="Assumption 1"):
        AdaptiveQLaw(reference(), model(), 300.0, 0.0)
    with pytest.raises(LawError, match="Assumption 1"):
        PDTypeLaw(reference(), model(), -1.0, 0.0)
    with pytest.raises(LawError, match="Omega_0"):
        AdaptiveQLaw(reference(), model(), 0.5, 5.0, AdaptiveQConfig(omega0=1.0))
    with pytest.raises(LawError, match="pi/T"):
        AdaptiveQLaw(reference(), model(), 0.5, 5.0, AdaptiveQConfig(omega_max=4000.0))

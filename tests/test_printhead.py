"""Printhead plant (Spiegel Ch. 5): models, rates, noise, laws and the Table 5.2 reproduction.

The reference is a documented surrogate (sim_plants/printhead/params.yaml, docs/printhead.md):
the dissertation's Fig. 5.4 has no formula. Noise seeds are unknown, so Table 5.2 is checked
by its ordering and by factor-2 bands on the ILILC row (extraction A38), with seed 0.
"""

import numpy as np
import pytest
from scipy.signal import freqz

from ilc_core.law import LawError
from ilc_core.persist import load_state, save_state
from sim_plants.experiment import run_experiment
from sim_plants.printhead.models import PARAMS, TruthLoop, control_model, controller
from sim_plants.printhead.rates import downsample, zoh_upsample
from sim_plants.printhead.reproduction import TABLE_5_2, acceptable, run_law, spiegel_metrics, table_5_2
from sim_plants.printhead.setup import PrintheadSetup


def _closed_loop_radius(plant, ctrl, q):
    A = np.block([[plant.A - ctrl.D[q] * np.outer(plant.B, plant.C), np.outer(plant.B, ctrl.C[q])],
                  [-np.outer(ctrl.B, plant.C), ctrl.A]])
    return np.max(np.abs(np.linalg.eigvals(A)))


def test_closed_loop_spectral_radii_match_extraction():
    """Extraction §3.5 derived check 1: -33.10 stable (0.9534/0.9656), +33.10 unstable, truth 0.9752/0.9855."""
    r = np.zeros(20)
    for zeros, expected in (("zeros", (0.9534, 0.9656)), ("zeros_as_printed", (1.0644, 1.0949))):
        m = control_model(r, zeros)
        np.testing.assert_allclose([np.max(np.abs(np.linalg.eigvals(a))) for a in m.A], expected, atol=1e-4)
    loop = TruthLoop()
    np.testing.assert_allclose([_closed_loop_radius(loop.plant, loop.ctrl, q) for q in (0, 1)], (0.9752, 0.9855),
                               atol=1e-4)


def test_controller_state_space_equals_pd_times_lowpass():
    """(5.67)-(5.69) with the 1x3 C^C (A27) equals C^PD(z) C^LP(z) of (5.64)-(5.65)."""
    col = PARAMS["truth"]
    c = controller(col)
    lp, ts, kd = col["lowpass"], col["sample_time"], PARAMS["controller"]["kd"]
    w = np.array([0.01, 0.3, 1.2, 2.9])
    z = np.exp(1j * w)
    for q, kp in enumerate((PARAMS["controller"]["kp_low"], PARAMS["controller"]["kp_high"])):
        ss = np.array([c.C[q] @ np.linalg.solve(zi * np.eye(3) - c.A, c.B) + c.D[q] for zi in z])
        _, lpf = freqz([lp["b"], lp["b"], 0], [1, lp["a1"], lp["a2"]], w)
        _, pd = freqz([kp + kd / ts, -kd / ts], [1, 0], w)
        np.testing.assert_allclose(ss, lpf * pd, rtol=1e-10)


def test_reference_is_rest_to_rest_on_the_rail():
    r = PrintheadSetup().default_reference()
    assert r.size == 1999
    assert r[0] == 0 and r[-1] == 0 and np.all(r >= 0) and np.max(r) <= 0.3
    assert np.max(np.abs(np.diff(r[:3]))) < 1e-12 and np.max(np.abs(np.diff(r[-3:]))) < 1e-12
    assert downsample(r, 2).size == 1000


def test_rate_conversion_round_trip():
    u = np.random.default_rng(0).standard_normal(1000)
    fast = zoh_upsample(u, 2, 1999)
    assert fast.size == 1999 and np.array_equal(downsample(fast, 2), u) and np.array_equal(fast[1::2], u[:999])
    with pytest.raises(ValueError, match="cover only"):
        zoh_upsample(u[:10], 2, 1999)


def test_noise_is_seeded_and_has_the_stated_statistics():
    setup = PrintheadSetup()
    r = setup.default_reference()
    u = np.zeros(r.size)
    a, b, c = setup.truth(r, seed=3), setup.truth(r, seed=3), setup.truth(r, seed=4)
    ya, yb, yc = a.run_trial(u).output, b.run_trial(u).output, c.run_trial(u).output
    assert np.array_equal(ya, yb) and not np.array_equal(ya, yc)
    assert not np.array_equal(ya, a.run_trial(u).output)  # the generator advances trial to trial
    # measured - encoder(true) of one noisy trial: the measurement noise alone (sigma 50 um)
    loop = TruthLoop()
    y_true, y_meas = loop.simulate(r, u, np.random.default_rng(9))
    res = PARAMS["noise"]["encoder_resolution"]
    w_y = y_meas - res * np.round(y_true / res)
    assert abs(np.std(w_y) / PARAMS["noise"]["measurement_std"] - 1) < 0.1


def test_table_5_2_ordering_and_ililc_band():
    """Table 5.2 after 9 trials: ILILC < gradient < P-type < stable inversion < feedback only;
    ILILC NRMSE within a factor 2 of 3.6e-4 and peak within a factor 2 of 0.34 mm (seed 0,
    tuned gains from params.yaml)."""
    rows = table_5_2(seed=0)
    order = ["ililc", "gradient", "ptype", "stable-inversion", "feedback"]
    nrmse = [rows[law]["nrmse"] for law in order]
    assert nrmse == sorted(nrmse), dict(zip(order, nrmse))
    n_ref, peak_ref = TABLE_5_2["ililc"]
    assert n_ref / 2 < rows["ililc"]["nrmse"] < 2 * n_ref
    assert peak_ref / 2 < rows["ililc"]["peak"] < 2 * peak_ref
    # ILILC converges to the noise plateau in a few trials (Fig. 5.5): below 1e-3 by trial 3
    assert max(rows["ililc"]["history"][2:]) < 1e-3


def test_tuned_gains_are_the_largest_acceptable_whole_numbers():
    """γ and P in params.yaml satisfy the §5.4.3 rule and γ+1, P+1 break it (seed 0)."""
    for law, option, gain in (("gradient", "gamma", PARAMS["gradient_gain"]), ("ptype", "gain", PARAMS["ptype_gain"])):
        assert acceptable([n for n, _ in run_law(law, options={option: gain})])
        assert not acceptable([n for n, _ in run_law(law, options={option: gain + 1})])


def test_acceptance_rule():
    assert acceptable([3e-3, 2e-3, 1e-3]) and not acceptable([3e-3, 2e-3, 2.1e-3])
    assert acceptable([3e-3, 4e-4, 4.5e-4])  # below the tolerance, later trials may rise
    assert spiegel_metrics([0, 2, 0], [0, 1, 0]) == (pytest.approx(np.sqrt(1 / 3) / 2), 1.0)


def test_experiment_json_and_law_state_round_trip(tmp_path):
    res = run_experiment("printhead", "ililc", 2, seed=1)
    assert res["plant"] == "printhead" and len(res["trials"]) == 2 and len(res["update_seconds"]) == 2
    setup = PrintheadSetup()
    r = setup.default_reference()
    law = setup.make_law("ililc", r)
    y = setup.truth(r).run_trial(law.initial_input()).output
    u1 = law.update(law.initial_input(), y)
    state = law.get_state()
    twin = setup.make_law("ililc", r)
    twin.set_state(state)
    restarted = setup.make_law("ililc", r)
    save_state(tmp_path / "law.npz", state)
    restarted.set_state(load_state(tmp_path / "law.npz"))
    assert restarted.trial == 1 and restarted.inner.trial == 1
    assert twin.trial == 1 and twin.inner.trial == 1
    assert np.array_equal(twin.update(u1, y), law.update(u1, y))


def test_bad_input_is_refused_without_nan():
    setup = PrintheadSetup()
    r = setup.default_reference()
    law = setup.make_law("ililc", r)
    y = np.zeros(r.size)
    y[500] = np.nan
    with pytest.raises(LawError, match="non-finite"):
        law.update(np.zeros(r.size), y)
    assert law.trial == 0
    with pytest.raises(LawError, match="samples"):
        law.update(np.zeros(10), np.zeros(10))
    with pytest.raises(LawError, match=r"unknown option\(s\) gamme for law 'ililc' on plant 'printhead'"):
        setup.make_law("ililc", r, {"gamme": 3})
    with pytest.raises(LawError, match="not available"):
        setup.make_law("prior-art", r)
    with pytest.raises(ValueError, match="model error"):
        setup.truth(r, model_error=-1.5)
    newton = setup.make_law("newton", r)
    # NMP control model: J is numerically singular / inv(J) overflows; refused, state kept, no NaN published
    with pytest.raises(LawError, match="non-minimum-phase"):
        newton.update(np.zeros(r.size), setup.truth(r).run_trial(np.zeros(r.size)).output)
    assert newton.trial == 0

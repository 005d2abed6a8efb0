"""Inkjet plant: drop-on-demand frequency simulation and the "inkjet" PlantSetup.

The paper gives no drop-velocity or DoD-frequency numbers (extraction 0, item 5): the sweep claims are
checked as orderings between pulses, with the figures printed in docs/pulse.md. The designed pulses track
the order-4 realisation of the surrogate reference (extraction 4.2; the paper's y_ref is not available) so
that the robust SDP takes seconds; bench/bench_pulse.py runs the same sweep on the order-8 designs.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest
from scipy.signal import lfilter

from ilc_core.pulse.reference import trapezoid
from ilc_core.pulse.request import PulseRequest, design_pulse
from sim_plants.inkjet import channel, dod
from sim_plants.inkjet.setup import InkjetSetup, design_reference
from sim_plants.registry import get_setup

REPO = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pulses(tmp_path_factory):
    cache_dir = tmp_path_factory.mktemp("pulse-cache")
    old = os.environ.get("ILC_CACHE_DIR")
    os.environ["ILC_CACHE_DIR"] = str(cache_dir)
    try:
        out = {}
        for method in ("robust-pdlf", "nominal"):
            r = design_pulse(PulseRequest(method=method, plant_preset="khalate2012", reference_order=4))
            assert r["success"], r["message"]
            out[method] = np.asarray(r["waveform"])
    finally:
        if old is None:
            os.environ.pop("ILC_CACHE_DIR")
        else:
            os.environ["ILC_CACHE_DIR"] = old
    out["trapezoid"] = trapezoid(channel.PARAMS["surrogate_reference"])
    return out


def test_pulse_train_is_superposition():
    """Ejection velocity of drop j = single response at k_e plus the residuals of drops 0..j-1."""
    num, den = channel.transfer_function(channel.vertices()[0])
    u = trapezoid(channel.PARAMS["surrogate_reference"])
    single = lfilter(num, den, np.r_[u, np.zeros(2000)])
    period, eject = 150, 41
    v = dod.ejection_velocities(u, num, den, period, 6, eject)
    expected = [sum(single[eject + (j - i) * period] for i in range(j + 1)) for j in range(6)]
    np.testing.assert_allclose(v, expected, rtol=1e-10, atol=1e-12)
    assert dod.period_samples(40e3) == 100 and dod.period_samples(5e3) == 800
    with pytest.raises(ValueError, match="DoD frequency"):
        dod.period_samples(0.0)


def test_eject_sample_is_peak_of_reference():
    y = design_reference(400)
    assert dod.eject_sample(y) == 41
    assert y[41] == pytest.approx(2.91, abs=0.01)


def test_low_frequency_drops_are_isolated(pulses):
    """At 1 kHz the residual of a drop has died out before the next: every drop equals the isolated one."""
    num, den = channel.transfer_function()
    for u in pulses.values():
        s = dod.sweep(u, num, den, [1e3], eject=41, drops=4)
        np.testing.assert_allclose(s.velocities[0], s.single, rtol=1e-3)


def test_robust_pulse_flattens_dod_spread(pulses):
    """Worst case over the nominal channel and the four vertices of the ejection-velocity spread over
    5-40 kHz (12 drops each): robust (Thm 2) < nominal-optimal (Lemma 1) < trapezoid, and the same order
    for the residual oscillation energy after 25 us (the shortest DoD period)."""
    deltas = np.vstack([[0.0, 0.0], channel.vertices()])
    res = dod.compare(pulses, deltas, dod.default_frequencies(), eject=41)
    worst = {k: v["worst_spread"] for k, v in res.items()}
    assert worst["robust-pdlf"] < 0.9 * worst["nominal"]
    assert worst["nominal"] < 0.5 * worst["trapezoid"]
    residual = {}
    for name, u in pulses.items():
        energies = []
        for d in deltas:
            num, den = channel.transfer_function(d)
            y = lfilter(num, den, np.r_[u, np.zeros(4000)])
            energies.append(np.sum(y[100:] ** 2))
        residual[name] = max(energies)
    assert residual["robust-pdlf"] < residual["nominal"] < residual["trapezoid"]
    # on the nominal channel the nominal-optimal pulse is the flattest (it is optimal there)
    nominal_model = {k: v["models"][0]["spread"] for k, v in res.items()}
    assert nominal_model["nominal"] < nominal_model["robust-pdlf"]


def test_setup_truth_and_noise():
    setup = get_setup("inkjet")
    assert isinstance(setup, InkjetSetup) and setup.laws == ("none", "norm-optimal")
    ref = setup.default_reference()
    assert ref.size == 800 and ref[0] == 0.0  # the default rational pulse length: designs fit one trial
    np.testing.assert_allclose(ref, design_reference(800))
    truth = setup.truth(ref, seed=1, model_error=0.0)
    u = np.zeros(800)
    u[:32] = trapezoid(channel.PARAMS["surrogate_reference"])
    num, den = channel.transfer_function()
    noise = truth.run_trial(u).output - lfilter(num, den, u)
    assert np.std(noise) == pytest.approx(channel.PARAMS["setup"]["measurement_noise"], rel=0.15)
    np.testing.assert_allclose(setup.truth(ref).delta, channel.vertices()[0])


def test_experiment_cli_norm_optimal_error_falls():
    out = subprocess.run([str(REPO / "ilc"), "experiment", "inkjet", "--law", "norm-optimal", "--trials", "10",
                          "--json"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr
    trials = json.loads(out.stdout)["trials"]
    assert len(trials) == 10
    nrmse = [t["nrmse"] for t in trials]
    assert all(b < a for a, b in zip(nrmse, nrmse[1:]))  # monotone with the truth at Delta_1, model nominal
    assert nrmse[-1] < 0.5 * nrmse[0]


def test_setup_law_options_refused_by_name():
    from ilc_core.law import LawError

    setup = get_setup("inkjet")
    ref = setup.default_reference()
    with pytest.raises(LawError, match=r"unknown option\(s\) gain for law 'norm-optimal' on plant 'inkjet'"):
        setup.make_law("norm-optimal", ref, {"gain": 3})
    with pytest.raises(LawError, match="'weight_change' must be a number"):
        setup.make_law("norm-optimal", ref, {"weight_change": "abc"})
    with pytest.raises(LawError, match="not available for plant 'inkjet'"):
        setup.make_law("ptype", ref)
    assert setup.make_law("norm-optimal", ref, {"weight_change": "1e-2"}).weight_change == 0.01
    assert setup.make_law("norm-optimal", ref).weight_change == channel.PARAMS["setup"]["laws"]["weight_change"]

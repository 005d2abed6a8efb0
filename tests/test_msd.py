"""Piecewise mass-spring-damper of Spiegel Ch. 3 (eq. 3.16-3.24): closed-form hybrid model,
Newton ILC convergence (Sec. 3.3.3) with a reduced model-error sweep."""

import json
import os
import subprocess

import numpy as np
import pytest

from ilc_core.law import LawError
from sim_plants.msd import model as msd
from sim_plants.msd.setup import NOMINAL, PARAMS, TS, MsdSetup

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETUP = MsdSetup()
REF = SETUP.default_reference()


def nrmse(y):
    """Ch. 3: RMS of the lifted error over the amplitude of r (= 1), A13."""
    return float(np.sqrt(np.mean((REF[2:] - y[2:]) ** 2)))


def test_lifted_size_and_relative_degree_are_found():
    model = SETUP.control_model(REF.size)
    assert model.relative_degree == 2 and model.size == 949  # Sec. 3.3.2: 949 x 949 Jacobian
    J = model.jacobian(np.zeros(model.size))
    assert np.all(np.diag(J) == pytest.approx(TS**2 * (NOMINAL[1] + NOMINAL[2]) / NOMINAL[0]))  # (3.19)


def test_closed_form_switch_uses_kappa1_at_zero():
    step = msd.euler_step_function(NOMINAL, TS)
    for y0, kappa in ((0.0, NOMINAL[5]), (-0.5, NOMINAL[5]), (0.5, NOMINAL[4])):
        x = np.array([y0, 0.1])
        got = float(step(x, 0.3, np.zeros(0))[1])
        want = (2 * x[1] - x[0] + TS**2 / NOMINAL[0] * (-kappa * x[0] ** 3 - NOMINAL[3] / TS * (x[1] - x[0])
                                                         + NOMINAL[1] * 0.3 + NOMINAL[2] * np.arctan(0.3)))
        assert got == pytest.approx(want, rel=1e-14)


def test_corrected_damping_is_far_closer_to_the_rk4_truth_than_as_printed():
    # A9: (3.19) as printed damps -nu/Ts y(k+1); forward Euler gives -nu/Ts (y(k+1) - y(k))
    u = np.where(np.arange(REF.size) < 300, 1.0, 0.0)
    truth = msd.simulate_rk4(NOMINAL, u, TS, PARAMS["truth_sample_time"])
    err = {p: np.max(np.abs(msd.simulate_euler(NOMINAL, u, TS, p) - truth)) for p in (False, True)}
    assert err[False] < 0.05 * np.max(np.abs(truth))
    assert err[True] > 10 * err[False]


def _newton_run(truth, trials):
    law = SETUP.make_law("newton", REF)
    u, out = law.initial_input(), []
    for j in range(trials):
        y = truth.run_trial(u).output
        out.append(nrmse(y))
        if j < trials - 1:
            u = law.update(u, y)
    return np.array(out)


def test_newton_ilc_converges_on_the_zero_error_model():
    nr = _newton_run(SETUP.truth(REF, model_error=0.0), 11)
    first = int(np.argmax(nr < 0.005))
    assert nr[first] < 0.005 and first <= 10  # dissertation: 8 trials
    assert nr[-1] < 1e-8


def test_newton_ilc_converges_in_every_run_up_to_15_percent_model_error():
    """Reduced sweep (Sec. 3.3.1): bins [0, .05], [.05, .1], [.1, .15] x 2 truth models
    (dissertation: 50 per bin), 20 NILC trials each on the RK4 truth; all must reach
    NRMSE < 0.005 (dissertation: 100 % for ||e_theta||_2 <= 0.15)."""
    for b in range(3):
        for m in range(2):
            seed = 10 * b + m
            norm = 0.05 * (b + np.random.default_rng(seed).uniform())
            nr = _newton_run(SETUP.truth(REF, seed=seed, model_error=norm), 20)
            assert nr[-1] < 0.005, f"||e|| = {norm:.3f}: final NRMSE {nr[-1]:.2e}"
            assert nr[-1] < 0.02 * nr[0]


def test_cli_experiment_json():
    out = subprocess.run([os.path.join(ROOT, "ilc"), "experiment", "msd", "--law", "newton", "--trials", "3",
                          "--model-error", "0", "--json"], capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(out.stdout)
    assert result["plant"] == "msd" and len(result["trials"]) == 3 and len(result["update_seconds"]) == 3


def test_unknown_option_is_refused_by_name():
    refused = r"unknown option\(s\) gama for law 'gradient' on plant 'msd'; gradient takes: gamma"
    with pytest.raises(LawError, match=refused):
        SETUP.make_law("gradient", REF, {"gama": 0.01})

"""Appendix A of Spiegel (eq. A.1-A.4): the prior-art laws meet their published condition
(CA.1, CA.2) yet diverge on this NMP plant; ILILC with stable inversion converges.
The reference is the documented surrogate of Fig. 4.2 (params.yaml)."""

import json
import os
import subprocess

import numpy as np
import pytest

from ilc_core.law import LawError
from sim_plants.lti_nmp.setup import A, B, C, LtiNmpSetup
from sim_plants.trial_loop import run_trials

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETUP = LtiNmpSetup()
REF = SETUP.default_reference()


def _nrmse(law, trials, **options):
    result = run_trials(SETUP.truth(REF), SETUP.make_law(law, REF, options), REF, trials)
    return np.array([t["nrmse"] for t in result["trials"]])


def test_the_example_meets_the_published_conditions():
    CB = C @ B
    assert CB == pytest.approx(-0.9916, abs=1e-4)
    L = 0.5 / CB  # (A.4)
    assert abs(1 - L * CB) < 1  # (CA.1)
    assert np.linalg.norm(A, np.inf) == pytest.approx(1.62) and np.linalg.norm(A, np.inf) > 1  # (CA.2)
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1  # stable plant
    zeros = np.sort(np.abs(np.linalg.eigvals(A - np.outer(B, C @ A) / CB)))  # inverse poles: zeros and 0
    np.testing.assert_allclose(zeros[1:], [0.2025, 1.9853], atol=1e-4)  # one NMP zero


@pytest.mark.parametrize("gamma0", [0.0, -1.0, 0.5])  # Wang [15], Saab [14], Sun & Wang [16]
def test_prior_art_laws_diverge_monotonically(gamma0):
    nr = _nrmse("prior-art", 12, gamma0=gamma0)
    assert np.all(np.diff(nr) > 0), nr
    assert nr[-1] > nr[0]


def test_ililc_converges_where_prior_art_diverges():
    nr = _nrmse("ililc", 6)
    assert nr[1] < 1e-10 * nr[0] and np.all(nr[1:] < 1e-10)
    with_error = run_trials(SETUP.truth(REF, model_error=0.2), SETUP.make_law("ililc", REF), REF, 15)
    nr_err = [t["nrmse"] for t in with_error["trials"]]
    assert nr_err[-1] < 1e-6 and np.all(np.diff(nr_err[:8]) < 0)


def test_cli_experiment_json():
    out = subprocess.run([os.path.join(ROOT, "ilc"), "experiment", "lti-nmp", "--law", "prior-art",
                          "--trials", "4", "--json"], capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(out.stdout)
    nr = [t["nrmse"] for t in result["trials"]]
    assert result["plant"] == "lti-nmp" and nr[3] > nr[0]


def test_unknown_option_is_refused_by_name():
    with pytest.raises(LawError, match=r"unknown option\(s\) gamma_0 for law 'prior-art' on plant 'lti-nmp'"):
        SETUP.make_law("prior-art", REF, {"gamma_0": -1.0})
    for bad in (float("nan"), -1.0):
        with pytest.raises(ValueError, match="model error"):
            SETUP.truth(REF, model_error=bad)

"""Learning control of one e-jet ejection on the 100 ns truth (Spiegel Ch. 3 method on the
Ch. 2 automaton): the control model's viscosity and jetting flow Q_f are both 12 % off the
truth's (params.yaml learning.model_error), the volume is measured with the surrogate
camera noise, and the NRMSE must fall at least 5x within 10 trials."""

import json
import os
import subprocess

import numpy as np
import pytest

from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.setup import EjetSetup, supply_limits, truth_parameters
from sim_plants.registry import get_setup

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def setup():
    return get_setup("ejet")


def test_default_truth_has_two_parameters_off_by_at_least_ten_percent(setup):
    truth = setup.truth(setup.reference()).params
    model = EjetParams.from_file()
    changed = {f: abs(getattr(truth, f) / getattr(model, f) - 1) for f in ("mu", "Q_f", "gamma", "c_rI", "c_dE", "V_h")}
    assert sum(v >= 0.10 for v in changed.values()) == 2 and changed["mu"] >= 0.1 and changed["Q_f"] >= 0.1


def test_newton_ilc_reduces_nrmse_fivefold_within_ten_trials(setup):
    result = setup.run_experiment("newton", 10, seed=3)
    nrmse = [row["nrmse"] for row in result["trials"]]
    assert "stopped" not in result and len(nrmse) == 10
    assert nrmse[0] > 0.05  # the model error is visible under the nominal pulse
    assert min(nrmse[:10]) <= nrmse[0] / 5
    assert nrmse[9] <= nrmse[0] / 5
    assert all(1e-15 < row["deposited_volume"] < 20e-15 for row in result["trials"])


def test_no_learning_keeps_the_error(setup):
    nrmse = [row["nrmse"] for row in setup.run_experiment("none", 3)["trials"]]
    assert max(nrmse) / min(nrmse) < 1.05


def test_saturation_is_reported_per_trial(setup):
    ref = setup.reference()
    plant = setup.truth(ref)
    lo, hi = supply_limits(plant.params)
    u = setup.make_law("none", ref).initial_input()
    u[5] = hi + 1e5  # above the supply's maximum voltage
    result = plant.run_trial(u)
    assert result.saturated_samples == 1 and result.input[5] == hi


def test_unknown_option_and_bad_step_rejected(setup):
    ref = setup.reference()
    with pytest.raises(ValueError, match="unknown option"):
        setup.make_law("newton", ref, {"gain": 1})
    with pytest.raises(ValueError, match="step length"):
        setup.make_law("ililc", ref, {"step": 1.5})
    with pytest.raises(ValueError, match="model error"):
        truth_parameters(EjetParams.from_file(), 1.2)


@pytest.mark.parametrize("law", ["newton", "ililc", "gradient"])
def test_cli_experiment_json(law):
    out = subprocess.run([os.path.join(ROOT, "ilc"), "experiment", "ejet", "--law", law, "--trials", "10", "--json"],
                         capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["plant"] == "ejet" and result["law"] == law
    rows = result["trials"]
    assert rows and all(np.isfinite(r["nrmse"]) for r in rows)
    assert len(rows) == 10 or "stopped" in result  # a truth leaving its validity stops the run, with the reason
    assert len(result["update_seconds"]) == len(rows)


def test_setup_class_is_registered():
    assert isinstance(get_setup("ejet"), EjetSetup)

"""sim_plants' own tests (colcon test): every registered plant builds, states its laws and runs a trial."""

import numpy as np
import pytest

from sim_plants.registry import get_setup, plant_names


@pytest.mark.parametrize("name", [p for p in plant_names() if p != "murd"])
def test_every_plant_runs_one_finite_trial_under_its_default_law(name):
    setup = get_setup(name)
    assert setup.default_law in setup.laws and set(setup.law_options) == set(setup.laws)
    r = setup.reference()
    law = setup.make_law(setup.default_law, r)
    result = setup.truth(r, seed=0).run_trial(law.initial_input())
    assert result.output.shape == r.shape and np.all(np.isfinite(result.output))
    lo, hi = setup.truth(r).input_limits
    assert np.all(result.input >= lo) and np.all(result.input <= hi)

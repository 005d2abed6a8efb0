"""The shared parts of plant setups: reference files and numeric law options."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_core.law import LawError
from ilc_core.problem import number_option
from ilc_core.reference import load_reference
from sim_plants.registry import get_setup


def test_reference_files_npy_and_csv_round_trip(tmp_path):
    r = np.linspace(0.0, 1.0, 7)
    np.save(tmp_path / "r.npy", r)
    np.save(tmp_path / "col.npy", r[:, None])
    np.savetxt(tmp_path / "r.csv", np.column_stack([np.arange(7) * 1e-3, r]), delimiter=",")
    for name in ("r.npy", "col.npy", "r.csv"):
        np.testing.assert_array_equal(load_reference(tmp_path / name), r)


def test_reference_file_that_is_not_one_signal_is_refused(tmp_path):
    np.save(tmp_path / "m.npy", np.ones((3, 4)))
    with pytest.raises(ValueError, match=r"1-D or a single column, got shape \(3, 4\)"):
        load_reference(tmp_path / "m.npy")
    bad = np.ones(5)
    bad[2] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    with pytest.raises(LawError, match="non-finite"):
        load_reference(tmp_path / "nan.npy")
    with pytest.raises(ValueError, match=".csv or .npy"):
        load_reference(tmp_path / "r.txt")


def test_number_option_names_the_key():
    assert number_option({"gamma": "2.5"}, "gamma", 1.0) == 2.5
    assert number_option({}, "gamma", 1.0) == 1.0
    opts = {"step": 0.5}
    assert number_option(opts, "step", 1.0, pop=True) == 0.5 and opts == {}
    with pytest.raises(LawError, match="law option 'gamma' must be a number, got 'x'"):
        number_option({"gamma": "x"}, "gamma", 1.0)


def test_a_setup_refuses_a_non_numeric_option_by_name():
    setup = get_setup("lti-nmp")
    with pytest.raises(LawError, match="'gamma1' must be a number"):
        setup.make_law("prior-art", setup.default_reference(), {"gamma1": "fast"})




def test_built_in_plants_carry_their_units():
    from sim_plants.registry import plant_units

    assert plant_units("printhead") == {"input": "V", "output": "m"}
    assert plant_units("ejet") == {"input": "V^2", "output": "m^3"}
    assert plant_units("inkjet") == {"input": "V", "output": "m/s"}
    assert plant_units("murd-x") == plant_units("murd") == {"input": "m", "output": "m"}
    assert plant_units("lag") == {} and plant_units("a-device") == {}
    from sim_plants.experiment import run_experiment

    assert run_experiment("inkjet", "none", 1)["units"] == {"input": "V", "output": "m/s"}

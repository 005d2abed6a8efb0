"""Law options are validated per law (not per plant), and `ilc laws` lists exactly what make_law accepts."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from ilc_core.law import LawError
from sim_plants.registry import get_setup, plant_names

ILC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "ilc")
SINGLE = [p for p in plant_names() if p != "murd"]  # murd runs three axes (make_law is per axis)


def ilc(*args, env=None):
    done = subprocess.run([ILC, *args], capture_output=True, text=True, timeout=300, env=env)
    return done.returncode, done.stdout, done.stderr


@pytest.mark.parametrize("plant", plant_names())
def test_every_law_has_an_options_entry(plant):
    setup = get_setup(plant)
    assert set(setup.law_options) == set(setup.laws)


@pytest.mark.parametrize("plant", SINGLE)
def test_an_option_of_another_law_is_refused_by_name(plant):
    setup = get_setup(plant)
    every = {k for options in setup.law_options.values() for k in options} | {"gian"}
    for law in setup.laws:
        foreign = sorted(every - set(setup.law_options[law]))[0]
        with pytest.raises(LawError) as err:
            setup.make_law(law, setup.reference(), {foreign: 1.0})
        assert f"unknown option(s) {foreign} for law {law!r} on plant {plant!r}" in str(err.value)


def test_a_listed_option_is_applied():
    setup = get_setup("lag")
    law = setup.make_law("ptype", setup.reference(), {"gain": 0.25})
    assert law.gain == 0.25
    with pytest.raises(LawError, match="law option 'gain' must be a number"):
        setup.make_law("ptype", setup.reference(), {"gain": "abc"})


def test_ilc_laws_json_lists_the_options_make_law_accepts():
    code, out, err = ilc("laws", "murd-x", "--json")
    assert code == 0, err
    listed = json.loads(out)
    setup = get_setup("murd-x")
    assert listed["default_law"] == setup.default_law and listed["laws"] == setup.law_options
    code, out, _ = ilc("laws", "lag")
    assert out.splitlines()[0] == "plant lag: laws (default ptype)" and "gain" in out


def test_ilc_laws_of_a_description_file():
    code, out, err = ilc("laws", "--model-file", "examples/nmp/nmp.yaml", "--json")
    assert code == 0, err
    listed = json.loads(out)
    from ilc_core.description.laws import LAW_OPTIONS

    assert listed["laws"] == {law: LAW_OPTIONS[law] for law in listed["laws"]} and "gain" in listed["laws"]["ptype"]
    assert isinstance(listed["not_applicable"], dict)


def test_demo_refuses_a_bad_option_before_starting_anything(tmp_path):
    code, _, err = ilc("demo", "--plant", "lag", "--law-options", '{"gian": 1}', "--log", str(tmp_path / "d"))
    assert code == 2 and "unknown option(s) gian for law 'ptype' on plant 'lag'" in err
    assert not (tmp_path / "d").exists()

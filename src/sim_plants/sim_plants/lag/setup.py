"""Setup of the lag plant: sinusoidal reference, truth with a gain error, P-type law."""

from __future__ import annotations

import pathlib

import numpy as np
import yaml

from ilc_core.law import Law
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.ptype import PTypeLaw
from ilc_core.problem import number_option
from sim_plants.plant import Plant, PlantSetup

PARAMS = yaml.safe_load((pathlib.Path(__file__).with_name("params.yaml")).read_text())


class LagPlant(Plant):
    name = "lag"

    def __init__(self, n_samples, b, seed=0):
        super().__init__(PARAMS["sample_time"], n_samples, PARAMS["input_limits"], seed)
        self.a, self.b = PARAMS["a"], b

    def _simulate(self, u):
        x, y = 0.0, np.empty(self.n_samples)
        for k in range(self.n_samples):
            y[k] = x
            x = self.a * x + self.b * u[k]
        return y + PARAMS["measurement_noise"] * self.rng.standard_normal(self.n_samples)


class LagSetup(PlantSetup):
    name = "lag"
    laws = ("none", "ptype")
    law_options = {"none": {}, "ptype": {"gain": f"P-type learning gain [-]; default {PARAMS['ptype_gain']}"}}
    default_law = "ptype"
    sample_time = PARAMS["sample_time"]

    def default_reference(self):
        k = np.arange(PARAMS["n_samples"])
        return 0.5 * (1 - np.cos(2 * np.pi * k / PARAMS["n_samples"]))

    def truth(self, reference, seed=0, model_error=None):
        err = PARAMS["truth_gain_error"] if model_error is None else float(model_error)
        return LagPlant(reference.size, PARAMS["b"] * (1 + err), seed)

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        if law == "none":
            return NoLearningLaw(reference)
        gain = number_option(options or {}, "gain", PARAMS["ptype_gain"])
        return PTypeLaw(reference, gain=gain, relative_degree=1)

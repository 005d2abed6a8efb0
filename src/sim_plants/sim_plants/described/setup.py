"""Setup of a plant described by a YAML file (docs/your_machine.md): the learner's problem comes from
ilc_core.description; this adds the truth simulation for `ilc experiment`, the generic plant node and
`ilc demo --model-file`.

The truth is the model file's ``truth`` block (default: its model), or, with a separate truth file, that
file's ``truth`` block (default: its model) with its own input and rate limits where it states them. The
truth applies the limits (Plant.run_trial), adds white measurement noise of ``noise_std`` and, with a
model error E, scales its output by 1 + E (a gain error against the control model).
"""

from __future__ import annotations

import math

import numpy as np

from ilc_core.description.problem import DescribedProblem
from ilc_core.description.schema import load_description
from ilc_core.lti.system import DiscreteLTI
from sim_plants.plant import Plant, PlantSetup


class DescribedPlant(Plant):
    """Truth simulation of a described channel: y = (1 + E) G u + v, v ~ N(0, noise_std^2), zero initial state."""

    def __init__(self, name: str, system: DiscreteLTI, n_samples: int, noise_std: float = 0.0,
                 input_limits=(-math.inf, math.inf), rate_limit: float | None = None, gain: float = 1.0,
                 seed: int = 0):
        super().__init__(system.sample_time, n_samples, input_limits, seed, rate_limit)
        self.name = name
        self.system, self.noise_std, self.gain = system, float(noise_std), float(gain)

    def _simulate(self, u):
        y = self.gain * self.system.simulate(u)
        if self.noise_std > 0:
            y = y + self.noise_std * self.rng.standard_normal(self.n_samples)
        return y


class DescribedSetup(DescribedProblem, PlantSetup):
    """A described plant: the model file's control problem plus the truth of the model or truth file."""

    def __init__(self, model_file, truth_file=None):
        super().__init__(load_description(model_file))
        self.truth_description = self.description if truth_file is None else load_description(truth_file)
        truth, model = self.truth_description, self.description
        if not math.isclose(truth.sample_time, model.sample_time, rel_tol=1e-12):
            raise ValueError(f"{truth.path}: sample_time {truth.sample_time:g} s differs from the model file's "
                             f"{model.sample_time:g} s ({model.path})")

    def truth(self, reference, seed=0, model_error=None) -> DescribedPlant:
        err = 0.0 if model_error is None else float(model_error)
        if not (math.isfinite(err) and err > -1):
            raise ValueError(f"model error must be a finite number > -1, got {model_error}")
        t, m = self.truth_description, self.description
        limits = t.input_limits if "input_limits" in t.raw else m.input_limits
        rate = t.rate_limit if "rate_limit" in t.raw else m.rate_limit
        return DescribedPlant(self.name, t.truth, np.asarray(reference).size, t.noise_std, limits, rate,
                              1.0 + err, seed)

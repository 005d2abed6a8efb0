"""Setup of the Ch. 3 MSD: sine reference (3.21), RK4 truth with relative parameter error
(3.24) or the zero-error forward-Euler truth, Newton / gradient ILC on the closed-form model."""

from __future__ import annotations

import pathlib

import numpy as np
import yaml

from ilc_core.law import Law
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.newton import NewtonLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.nonlinear import CasadiLiftedModel
from ilc_core.problem import number_option
from sim_plants.msd import model as msd
from sim_plants.msd.perturb import relative_error
from sim_plants.plant import Plant, PlantSetup

PARAMS = yaml.safe_load((pathlib.Path(__file__).with_name("params.yaml")).read_text())
LAW_OPTIONS = {  # --option KEY=VALUE accepted by make_law, per law
    "newton": {"track_condition": "record the condition number of the lifted Jacobian per trial: true | false; "
                                  "default false",
               "solver": f"solver of (3.15): inverse | triangular; default {PARAMS['newton_solver']}"},
    "gradient": {"gamma": f"gradient ILC step [-]; default {PARAMS['gradient_gamma']} (< 2 / ||J(0)||^2 = 0.0175)"},
    "feedback": {}}
TS = float(PARAMS["model_sample_time"])
NOMINAL = msd.theta_vector(PARAMS["nominal"])


class MsdPlant(Plant):
    """Truth: RK4 of (3.16) (``rk4=True``) or the forward-Euler recursion itself (zero error)."""

    name = "msd"

    def __init__(self, n_samples, theta, rk4=True, seed=0):
        super().__init__(TS, n_samples, PARAMS["input_limits"], seed)
        self.theta, self.rk4 = np.asarray(theta, dtype=float), bool(rk4)

    def _simulate(self, u):
        if self.rk4:
            return msd.simulate_rk4(self.theta, u, TS, float(PARAMS["truth_sample_time"]))
        return msd.simulate_euler(self.theta, u, TS, bool(PARAMS["damping_as_printed"]))


class MsdSetup(PlantSetup):
    name = "msd"
    laws = ("newton", "gradient", "feedback")
    law_options = LAW_OPTIONS
    default_law = "newton"
    sample_time = TS

    def default_reference(self):
        k = np.arange(int(PARAMS["n_samples"]))
        return np.where(k > 0, np.sin((k - 1) * TS), 0.0)  # (3.21)

    def truth(self, reference, seed=0, model_error=None):
        norm = PARAMS["model_error"] if model_error is None else float(model_error)
        if norm == 0.0:
            return MsdPlant(len(reference), NOMINAL, rk4=False, seed=seed)  # the zero-error simulation
        e = relative_error(norm, NOMINAL.size, np.random.default_rng([seed, 3]))
        return MsdPlant(len(reference), NOMINAL * (1.0 + e), rk4=True, seed=seed)  # (3.24)

    def control_model(self, n_samples) -> CasadiLiftedModel:
        """Lifted closed-form hybrid model (3.11) of (3.19); mu = 2 is found, not assumed."""
        step = msd.euler_step_function(NOMINAL, TS, bool(PARAMS["damping_as_printed"]))
        return CasadiLiftedModel(step, msd.output_function(), np.zeros(2), n_samples, name="MSD model")

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        options = options or {}
        if law == "feedback":
            return NoLearningLaw(reference)
        model = self.control_model(len(reference))
        if law == "gradient":
            return GradientLaw(reference, model, number_option(options, "gamma", PARAMS["gradient_gamma"]))
        return NewtonLaw(reference, model, track_condition=bool(options.get("track_condition", False)),
                         solver=str(options.get("solver", PARAMS["newton_solver"])))

"""Setup of the Appendix A plant: truth (A.3) with an optional input-gain error, laws on the
exact model (prior-art A.2, ILILC with LTI stable inversion, gradient, Newton, ...)."""

from __future__ import annotations

import pathlib

import numpy as np
import yaml

from ilc_core.inversion import LtiStableInverse
from ilc_core.law import Law
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.prior_art import PriorArtLaw
from ilc_core.laws.stable_inversion import StableInversionLaw
from ilc_core.nonlinear import Lifting, LinearLiftedMap
from ilc_core.problem import number_option
from sim_plants.cart_pendulum.setup import rest_to_rest
from sim_plants.plant import Plant, PlantSetup

PARAMS = yaml.safe_load((pathlib.Path(__file__).with_name("params.yaml")).read_text())
LAW_OPTIONS = {  # --option KEY=VALUE accepted by make_law, per law
    "prior-art": {"gain_factor": f"L = gain_factor (C B)^-1 (A.4) [-]; default {PARAMS['gain_factor']}",
                  "gamma1": f"weight of the current error in (A.2) [-]; default {PARAMS['gamma1']}",
                  "gamma0": f"weight of the previous error in (A.2) [-]; default {PARAMS['gamma0']}"},
    "gradient": {"gamma": f"gradient ILC step [-]; default {PARAMS['gradient_gamma']} (< 2 / ||J||^2 = 0.142)"},
    "ililc": {}, "newton": {}, "stable-inversion": {}, "feedback": {}}
A, B, C = (np.array(PARAMS[k], dtype=float) for k in ("A", "B", "C"))


def lifted_matrix(n_samples: int, b=B) -> np.ndarray:
    """Lifted model of (A.1) with mu = 1: J[i, j] = C A^(i-j) b for i >= j (Markov parameters)."""
    M = n_samples - 1
    h = np.empty(M)
    x = np.asarray(b, dtype=float).copy()
    for i in range(M):
        h[i] = C @ x
        x = A @ x
    J = np.zeros((M, M))
    for i in range(M):
        J[i, : i + 1] = h[i::-1]
    return J


class LtiNmpPlant(Plant):
    """x(k+1) = A x + b u, y = C x, x(0) = 0 (A.1, A.3)."""

    name = "lti-nmp"

    def __init__(self, n_samples, b=B, seed=0):
        super().__init__(1.0, n_samples, PARAMS["input_limits"], seed)
        self.b = np.asarray(b, dtype=float)

    def _simulate(self, u):
        x, y = np.zeros(3), np.empty(self.n_samples)
        for k in range(self.n_samples):
            y[k] = C @ x
            x = A @ x + self.b * u[k]
        return y


class LtiNmpSetup(PlantSetup):
    name = "lti-nmp"
    laws = ("prior-art", "ililc", "gradient", "newton", "stable-inversion", "feedback")
    law_options = LAW_OPTIONS
    default_law = "prior-art"
    sample_time = 1.0  # the appendix is in samples

    def default_reference(self):
        ref = PARAMS["reference"]
        return rest_to_rest(ref["n_samples"], ref["lead_zeros"], ref["move_samples"], ref["trail_zeros"],
                            ref["amplitude"])

    def truth(self, reference, seed=0, model_error=None):
        err = PARAMS["model_error"] if model_error is None else float(model_error)
        if not np.isfinite(err) or err <= -1.0:
            raise ValueError(f"model error (relative input-gain error) must be finite and > -1, got {err}")
        return LtiNmpPlant(len(reference), B * (1.0 + err), seed)

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        options = options or {}
        n = len(reference)
        if law == "feedback":
            return NoLearningLaw(reference)
        if law == "prior-art":
            gain = number_option(options, "gain_factor", PARAMS["gain_factor"]) / float(C @ B)  # (A.4)
            return PriorArtLaw(reference, gain, number_option(options, "gamma1", PARAMS["gamma1"]),
                               number_option(options, "gamma0", PARAMS["gamma0"]))
        if law in ("ililc", "stable-inversion"):
            inverse = LtiStableInverse(A, B, C, n)
            return IlilcLaw(reference, inverse) if law == "ililc" else StableInversionLaw(reference, inverse)
        model = LinearLiftedMap(Lifting(n, 1), lifted_matrix(n), name="App. A lifted model")
        if law == "gradient":
            return GradientLaw(reference, model, number_option(options, "gamma", PARAMS["gradient_gamma"]))
        return NewtonLaw(reference, model)

"""Setup of the inkjet plant: one trial = one actuation pulse through the channel of Khalate et al.

Trial: the pulse u [V] of N = setup.n_samples = 800 samples (200 us, the default length of the designed
rational pulses, which are certified only from ~800 samples on) drives the channel H(q, Delta),
eq. (2)-(7), from rest; the output is the meniscus velocity y [m/s] over the same N samples.
Truth: the channel at Delta = model_error * Delta_v (v = setup.truth_vertex, default the printed
Delta_1 at model_error = 1; 0 = the nominal model) plus white measurement noise of
setup.measurement_noise m/s. Reference: the y_ref the pulse design tracks (the ERA order-8 realisation
of the documented surrogate, ilc_core.pulse.reference; the paper's y_ref is not available). Laws run
on the lifted nominal channel: ``none`` and ``norm-optimal`` (options ``weight_error``, ``weight_input``,
``weight_change``). P-type is not offered: with h(1) = 1.2e-3 and the non-minimum-phase zeros at 2.44 and
1.008 it diverges on this channel (NRMSE 0.23 -> 82 within 3 trials at gain 50 V/(m/s)).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from ilc_core.law import Law
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.lifted.model import LiftedLTI
from ilc_core.problem import number_option
from sim_plants.inkjet.channel import PARAMS, SAMPLE_TIME, transfer_function, vertices
from sim_plants.plant import Plant, PlantSetup

SETUP = PARAMS["setup"]


def design_reference(n_samples: int) -> np.ndarray:
    """y_ref(0..n-1) [m/s] of the realised surrogate reference (what the pulse design tracks)."""
    from ilc_core.pulse.era import pulse_response
    from ilc_core.pulse.reference import realise, surrogate_samples

    recipe = PARAMS["surrogate_reference"]
    num, den = transfer_function()
    ref = realise(surrogate_samples(num, den, recipe), int(recipe["order"]), int(recipe["hankel_size"]), True)
    return pulse_response(ref.A, ref.B, ref.C, n_samples)


class InkjetPlant(Plant):
    """The channel at one Delta, from rest each trial, with velocity measurement noise."""

    name = "inkjet"

    def __init__(self, n_samples: int, delta, noise: float, seed: int = 0):
        super().__init__(SAMPLE_TIME, n_samples, SETUP["input_limits"], seed)
        self.delta = np.asarray(delta, dtype=float)
        self.numerator, self.denominator = transfer_function(self.delta)
        self.noise = float(noise)

    def _simulate(self, u):
        y = lfilter(self.numerator, self.denominator, u)
        return y + self.noise * self.rng.standard_normal(self.n_samples)


class InkjetSetup(PlantSetup):
    name = "inkjet"
    units = {"input": "V", "output": "m/s"}  # piezo voltage, meniscus velocity
    laws = ("none", "norm-optimal")
    law_options = {"none": {}, "norm-optimal": {
        "weight_error": f"q_e, weight of ||e||^2 [1/(m/s)^2]; default {SETUP['laws']['weight_error']:g}",
        "weight_input": f"r, weight of ||u||^2 [1/V^2]; default {SETUP['laws']['weight_input']:g}",
        "weight_change": f"s, weight of ||u_j+1 - u_j||^2 [1/V^2]; default {SETUP['laws']['weight_change']:g}"}}
    default_law = "norm-optimal"
    sample_time = SAMPLE_TIME

    def default_reference(self):
        return design_reference(int(SETUP["n_samples"]))

    def truth(self, reference, seed=0, model_error=None):
        """The channel at Delta = model_error * Delta_v (default model_error from params.yaml)."""
        err = float(SETUP["truth_model_error"] if model_error is None else model_error)
        if not np.isfinite(err):
            raise ValueError(f"model error must be finite, got {model_error}")
        delta = err * vertices()[int(SETUP["truth_vertex"])]
        return InkjetPlant(np.asarray(reference).size, delta, SETUP["measurement_noise"], seed)

    def make_law(self, law, reference, options=None) -> Law:
        self.check_law(law, options)
        options = dict(options or {})
        if law == "none":
            return NoLearningLaw(reference)
        num, den = transfer_function()
        model = LiftedLTI.from_transfer_function(num, den, np.asarray(reference).size, SAMPLE_TIME)
        weights = [number_option(options, k, SETUP["laws"][k]) for k in ("weight_error", "weight_input",
                                                                         "weight_change")]
        return NormOptimalLaw(reference, model, *weights)
